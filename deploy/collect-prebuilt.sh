#!/usr/bin/env bash
# Collects a release binary built on this machine and the shared libraries it links from outside
# the system (libtorch and its companions from the torch wheel) into deploy/.prebuilt/, the
# build context of the Dockerfile's `runtime-prebuilt` target:
#   deploy/.prebuilt/bin/graspd          the binary, debug line tables stripped
#   deploy/.prebuilt/lib/graspd/*.so*    what ldd resolves outside /lib and /usr/lib
# The binary finds them through its rpath $ORIGIN/../lib/graspd, as in the full build.
# Usage: deploy/collect-prebuilt.sh [BINARY]   (default: target/release/graspd)
# The host must run the image's Debian release (bookworm) or an older glibc.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
binary=${1:-$root/target/release/graspd}
out=$root/deploy/.prebuilt

[[ -x "$binary" ]] || {
    echo "collect-prebuilt: no binary at $binary (make release)" >&2
    exit 1
}
stamp=$out/.source
source_id="$(stat -c '%s %Y' "$binary") $binary"
if [[ -f "$stamp" && "$(cat "$stamp")" == "$source_id" ]]; then
    echo "collect-prebuilt: $out is up to date" >&2
    exit 0
fi

rm -rf "$out"
mkdir -p "$out/bin" "$out/lib/graspd"
objcopy --strip-debug "$binary" "$out/bin/graspd"
mapfile -t libs < <(ldd "$binary" | awk '$2 == "=>" && $3 ~ /^\// && $3 !~ /^\/(usr\/)?lib(64|32)?\// { print $3 }')
if ((${#libs[@]} == 0)); then
    echo "collect-prebuilt: ldd found no libtorch libraries for $binary" >&2
    exit 1
fi
for lib in "${libs[@]}"; do
    cp -L "$lib" "$out/lib/graspd/"
done
"$out/bin/graspd" --version >/dev/null
echo "$source_id" >"$stamp"
echo "collect-prebuilt: $(basename "$binary") and ${#libs[@]} libraries ($(du -sh "$out" | cut -f1)) in $out" >&2
