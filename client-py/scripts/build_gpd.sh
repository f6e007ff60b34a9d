#!/usr/bin/env bash
# Build GPD (atenpas/gpd) with its Eigen classifier, for the GPD peer row of the PlanGrasps
# latency benchmark (python -m graspd.bench_plan with GPD_DETECT / GPD_CONFIG set).
#
#   client-py/scripts/build_gpd.sh GPD_CHECKOUT BUILD_DIR
#
# GPD_CHECKOUT: a checkout of https://github.com/atenpas/gpd (tested at 6327f20, "Add info
#               about runtime to README"). Its classifier weights are kept outside the git
#               history (models/lenet/*/params/ip1_weights.bin and the Caffe/OpenVINO blobs are
#               absent from a plain mirror; `git clone` of such a mirror then reports "checkout
#               failed", but every source and config file is written and the build works), so
#               this script writes placeholder weights of the shapes the Eigen loader expects:
#               GPD's *timings* with them are valid, its grasp *scores* are not.
# BUILD_DIR:    where the build goes; detect_grasps ends up as BUILD_DIR/detect_grasps.
#
# Environment (optional):
#   WEIGHTS_DIR  placeholder weights folder   (default BUILD_DIR/weights)
#   CFG_DIR      benchmark configs folder     (default BUILD_DIR/cfg)
#   JOBS         parallel compile jobs        (default 2)
#   SKIP_APT=1   do not apt-get install the build dependencies
#
# Tested on Debian 12 (bookworm): cmake 3.25, g++ 12.2, PCL 1.13, Eigen 3.4, OpenCV 4.6. The
# compile of the detect_grasps target alone took 1 min 38 s with 2 jobs on a 2-core Xeon (the
# apt step, about 490 packages / 311 MB, comes on top). Afterwards, from the repository root:
#
#   GPD_DETECT=BUILD_DIR/detect_grasps GPD_CONFIG=CFG_DIR/eigen_30.cfg \
#       .venv/bin/python -m graspd.bench_plan --calls 20 --warmup 3
#
# (and again with eigen_1000.cfg). Not run by CI.
set -euo pipefail

if [[ $# -ne 2 ]]; then
    echo "usage: $0 GPD_CHECKOUT BUILD_DIR" >&2
    exit 2
fi
SRC=$(realpath "$1")
mkdir -p "$2"
BUILD=$(realpath "$2")
WEIGHTS_DIR=${WEIGHTS_DIR:-$BUILD/weights}
CFG_DIR=${CFG_DIR:-$BUILD/cfg}
JOBS=${JOBS:-2}
[[ -f "$SRC/CMakeLists.txt" && -f "$SRC/cfg/eigen_params.cfg" ]] || {
    echo "$SRC does not look like a GPD checkout" >&2
    exit 2
}

# 1. Build dependencies (Debian packages). libpcl-dev pulls in VTK, Boost, FLANN and Qt, which
#    GPD's CMakeLists links through ${PCL_LIBRARIES}; OpenCV is needed for the grasp images
#    even with the Eigen classifier.
if [[ "${SKIP_APT:-0}" != 1 ]]; then
    apt-get update
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
        cmake make g++ libpcl-dev libeigen3-dev libopencv-dev
fi

# 2. Source fix: GPD's CMakeLists.txt hard-codes `set(CMAKE_BUILD_TYPE Debug)`, a normal
#    variable that shadows -DCMAKE_BUILD_TYPE=Release from the command line (the build would be
#    its -O3 ... flags plus -g and without -DNDEBUG, i.e. with Eigen's run-time assertions on).
#    Make it a default instead. This is the only change; the code compiles as is against
#    PCL 1.13 / g++ 12 (no errors; one lto-wrapper note). Measured on the benchmark frame, the
#    upstream (Debug) and Release binaries run equally fast, so the fix is for correctness of
#    the "Release" label, not speed.
if grep -q '^set(CMAKE_BUILD_TYPE Debug)$' "$SRC/CMakeLists.txt"; then
    sed -i 's/^set(CMAKE_BUILD_TYPE Debug)$/if(NOT CMAKE_BUILD_TYPE)\n  set(CMAKE_BUILD_TYPE Release)\nendif()/' \
        "$SRC/CMakeLists.txt"
fi

# 3. Configure and build. With USE_CAFFE, USE_OPENVINO and USE_OPENCV all OFF (their defaults),
#    GPD builds its own Eigen implementation of the LeNet classifier (src/gpd/net/
#    eigen_classifier.cpp). The project's CMAKE_CXX_FLAGS already carry
#    "-O3 -march=native -mtune=intel -msse4.2 -mavx2 -mfma -flto -fopenmp ..." (so the binary
#    needs an AVX2/FMA CPU and is specific to the build machine); Release adds -O3 -DNDEBUG.
#    Only the detect_grasps executable is needed: its target is gpd_detect_grasps.
cmake -S "$SRC" -B "$BUILD" \
    -DCMAKE_BUILD_TYPE=Release \
    -DUSE_CAFFE=OFF -DUSE_OPENVINO=OFF -DUSE_OPENCV=OFF \
    -DUSE_PCL_GPU=OFF -DBUILD_DATA_GENERATION=OFF \
    2>&1 | tee "$BUILD/cmake.log"
( time make -C "$BUILD" -j"$JOBS" gpd_detect_grasps ) 2>&1 | tee "$BUILD/make.log"
test -x "$BUILD/detect_grasps"

# 4. Placeholder weights. EigenClassifier (src/gpd/net/eigen_classifier.cpp) reads eight raw
#    little-endian float32 files from the folder named by `weights_file` (the name is
#    concatenated as is, so it must end in '/'); the network is fixed in code for 60x60x15
#    grasp images:
#      conv1: 20 filters 5x5 over 15 channels -> conv1_weights 20*15*5*5 = 7500, conv1_biases 20
#      conv2: 50 filters 5x5 over 20 channels -> conv2_weights 50*20*5*5 = 25000, conv2_biases 50
#      ip1:   500 units over 50*12*12 = 7200  -> ip1_weights 500*7200 = 3600000, ip1_biases 500
#      ip2:   2 units over 500                -> ip2_weights 2*500 = 1000, ip2_biases 2
#    (The checkout's own files of the other seven have exactly these sizes; ip1_weights.bin, the
#    one large file, is the one missing.) Values: seeded Gaussian, sigma 0.01, so that the
#    candidates get distinct scores for the selection step to sort (all-zero weights would tie
#    every score at 0). The values only enter dense arithmetic, so timings do not depend on
#    them.
mkdir -p "$WEIGHTS_DIR"
python3 - "$WEIGHTS_DIR" <<'PY'
import random
import sys
from array import array
from pathlib import Path

out = Path(sys.argv[1])
shapes = {
    "conv1_weights": 20 * 15 * 5 * 5, "conv1_biases": 20,
    "conv2_weights": 50 * 20 * 5 * 5, "conv2_biases": 50,
    "ip1_weights": 500 * 50 * 12 * 12, "ip1_biases": 500,
    "ip2_weights": 2 * 500, "ip2_biases": 2,
}
rng = random.Random(0)
for name, n in shapes.items():
    values = array("f", (rng.gauss(0.0, 0.01) for _ in range(n)))
    if sys.byteorder != "little":
        values.byteswap()
    (out / f"{name}.bin").write_bytes(values.tobytes())
    print(f"{name}.bin: {n} float32 ({4 * n} bytes)")
PY

# 5. Benchmark configs: copies of cfg/eigen_params.cfg with absolute paths (detect_grasps
#    resolves the relative ones against its working directory), the placeholder weights,
#    num_threads = 2, num_samples = 30 or 1000, and every plot_* flag off (each one opens a
#    PCL/VTK window and blocks; there is no display on a benchmark machine). Everything else is
#    eigen_params' default.
mkdir -p "$CFG_DIR"
for samples in 30 1000; do
    sed -e "s|^hand_geometry_filename = .*|hand_geometry_filename = $SRC/cfg/hand_geometry.cfg|" \
        -e "s|^image_geometry_filename = .*|image_geometry_filename = $SRC/cfg/image_geometry_15channels.cfg|" \
        -e "s|^weights_file = .*|weights_file = $WEIGHTS_DIR/|" \
        -e "s|^num_samples = .*|num_samples = $samples|" \
        -e "s|^num_threads = .*|num_threads = 2|" \
        -e "s|^\(plot_[a-z_]*\) = .*|\1 = 0|" \
        "$SRC/cfg/eigen_params.cfg" > "$CFG_DIR/eigen_$samples.cfg"
done
echo "detect_grasps: $BUILD/detect_grasps"
echo "configs:       $CFG_DIR/eigen_30.cfg $CFG_DIR/eigen_1000.cfg"
