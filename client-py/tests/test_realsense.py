"""graspd-realsense without hardware: simulated D435 depth frames recorded through
pyrealsense2's software device and recorder (``.db3``), played back through the capture code
path (filters, alignment), and planned by a real ``graspd serve``; the CLI's output and its
rerun recording; the errors for missing devices and files."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from graspd.realsense import (
    RealSenseError,
    RealSenseSource,
    import_pyrealsense2,
    main,
    plan_stream,
    write_recording,
)

try:
    rs = import_pyrealsense2()
except ImportError as error:  # pragma: no cover - depends on the environment
    pytest.skip(f"pyrealsense2 unavailable: {error}", allow_module_level=True)

pytest.importorskip("pybullet")

from graspd.process import ServerProcess, default_binary
from graspd.sim.camera import DepthFrame
from graspd.sim.frames import simulate_frame

WORKSPACE = [[-0.25, -0.25, -0.02], [0.25, 0.25, 0.3]]
SEEDS = (3, 4)

Frames = list[DepthFrame]
Capsys = pytest.CaptureFixture[str]


@pytest.fixture(scope="module")
def frames() -> Frames:
    return [simulate_frame(seed=s, objects="700-999", clutter=3, rgb=True) for s in SEEDS]


def _k(frame: DepthFrame) -> tuple[float, float, float, float]:
    k = frame.intrinsics
    return (k.fx, k.fy, k.cx, k.cy)


@pytest.fixture(scope="module")
def recording(frames: Frames, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three frames: seed 3, seed 4, seed 3 again, with the simulated D435's intrinsics (the
    same for both seeds; the camera poses differ, the tests plan with the first one's)."""
    path = tmp_path_factory.mktemp("rs") / "sim.db3"
    depths = [frames[0].depth_mm, frames[1].depth_mm, frames[0].depth_mm]
    return write_recording(path, depths, _k(frames[0]), depth_scale=0.001, fps=30)


@pytest.fixture(scope="module")
def server() -> Iterator[ServerProcess]:
    if not default_binary().exists():
        pytest.skip(f"{default_binary()} not built")
    with ServerProcess() as process:
        yield process


def test_simulated_frames_are_d435_sized(frames: Frames) -> None:
    for frame in frames:
        assert frame.depth_mm.dtype == np.uint16
        assert frame.depth_mm.shape == (480, 640)
        assert (frame.depth_mm > 0).mean() > 0.5
    assert _k(frames[0]) == _k(frames[1])


def test_playback_returns_recorded_depth_and_intrinsics(frames: Frames,
                                                        recording: Path) -> None:
    with RealSenseSource(playback=recording) as source:
        assert source.depth_scale == 0.001
        assert source.device_name == "graspd software D435"
        captures = list(source.frames())
    assert [c.index for c in captures] == [0, 1, 2]
    assert [c.frame_number for c in captures] == [0, 1, 2]
    assert [c.timestamp_ms for c in captures] == pytest.approx([0.0, 1000 / 30, 2000 / 30])
    expected = [frames[0].depth_mm, frames[1].depth_mm, frames[0].depth_mm]
    for capture, depth in zip(captures, expected, strict=True):
        assert capture.intrinsics == pytest.approx(_k(frames[0]))
        assert (capture.width, capture.height) == (640, 480)
        assert capture.depth_scale == 0.001
        assert capture.depth.dtype == np.uint16
        np.testing.assert_array_equal(capture.depth, depth)
        assert capture.color is None


def test_played_back_frames_deproject_like_the_simulator(frames: Frames,
                                                         recording: Path) -> None:
    with RealSenseSource(playback=recording) as source:
        capture = next(source.frames())
    points = capture.points()
    expected = frames[0].deproject()
    assert points.shape == expected.shape
    np.testing.assert_allclose(points, expected, atol=1e-6)


def test_playback_plans_grasps_through_the_server(frames: Frames, recording: Path,
                                                  server: ServerProcess) -> None:
    pose = frames[0].world_from_camera
    with server.client(timeout=60) as client, RealSenseSource(playback=recording) as source:
        results = list(plan_stream(source, client, world_from_camera=pose, workspace=WORKSPACE,
                                   max_grasps=5))
    assert [c.index for c, _ in results] == [0, 1, 2]
    first, third = results[0][1], results[2][1]
    for _, result in results:
        assert not isinstance(result, Exception), result
    assert 0 < len(first.grasps) <= 5
    assert first.gripper is not None and first.gripper.name == "franka_hand"
    ranks = [g.rank for g in first.grasps]
    assert ranks == sorted(ranks, reverse=True)
    for grasp in first.grasps:  # in the workspace of the world frame
        p = grasp.pose_in_world[:3, 3]
        assert np.all(p >= np.array(WORKSPACE[0]) - 0.05)
        assert np.all(p <= np.array(WORKSPACE[1]) + 0.05)
    # Frames 0 and 2 carry the same depth: the same grasps (the planner is seeded).
    np.testing.assert_allclose([g.pose_in_world for g in third.grasps],
                               [g.pose_in_world for g in first.grasps], atol=1e-9)


def test_every_and_frames_pick_the_planned_frames(recording: Path,
                                                  server: ServerProcess) -> None:
    with server.client(timeout=60) as client:
        with RealSenseSource(playback=recording) as source:
            every = [c.index for c, _ in plan_stream(source, client, every=2, max_grasps=1)]
        with RealSenseSource(playback=recording) as source:
            first = [c.index for c, _ in plan_stream(source, client, frames=1, max_grasps=1)]
    assert every == [0, 2]
    assert first == [0]


def test_cli_prints_grasps_and_saves_rerun(frames: Frames, recording: Path, server: ServerProcess,
                                           tmp_path: Path, capsys: Capsys) -> None:
    pose_file = tmp_path / "world_from_camera.npy"
    np.save(pose_file, frames[0].world_from_camera)
    rrd = tmp_path / "grasps.rrd"
    workspace = [str(v) for v in np.ravel(WORKSPACE)]
    argv = ["--address", server.address, "--playback", str(recording), "--every", "2",
            "--camera-pose", str(pose_file), "--workspace", *workspace, "--top", "3"]
    assert main([*argv, "--json", "--rerun", f"save:{rrd}"]) == 0
    records = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["frame"] for r in records] == [0, 2]
    for record in records:
        assert record["size"] == [640, 480]
        assert record["intrinsics"] == pytest.approx(list(_k(frames[0])))
        assert record["depth_scale"] == 0.001
        assert 1 <= len(record["grasps"]) <= 3
        assert record["num_grasps"] >= len(record["grasps"])
        assert set(record["grasps"][0]) >= {"rank", "width", "position", "approach"}
    data = rrd.read_bytes()
    assert data[:4] == b"RRF2"
    for entity in (b"world/camera/depth", b"world/camera/points", b"world/grasps"):
        assert entity in data
    # `save:DIR`, as the server takes it: one new file in the folder.
    folder = tmp_path / "recordings"
    assert main([*argv, "--frames", "1", "--json", "--rerun", f"save:{folder}"]) == 0
    capsys.readouterr()
    [saved] = folder.glob("graspd-realsense-*.rrd")
    assert saved.read_bytes()[:4] == b"RRF2"

    # With the table plane the server measures each frame's depth-scale factor (1 here: the
    # recording's depths are the simulator's, unbiased).
    assert main([*argv, "--frames", "1", "--json", "--support-plane", "0", "0", "1", "0"]) == 0
    [known] = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert known["depth_scale_factor"] == pytest.approx(1.0, abs=0.003)

    assert main([*argv, "--frames", "1"]) == 0
    text = capsys.readouterr().out
    assert "depth scale 0.001 m" in text
    assert "frame 0 (#0, 640x480):" in text
    assert "frame 2" not in text
    assert "approach" in text


def test_decimation_and_filters_scale_the_intrinsics(frames: Frames,
                                                     recording: Path) -> None:
    fx, fy, cx, cy = _k(frames[0])
    with RealSenseSource(playback=recording, decimation=2, spatial=True,
                         temporal=True) as source:
        captures = list(source.frames())
    assert len(captures) == 3
    for capture in captures:
        assert (capture.width, capture.height) == (320, 240)
        assert capture.intrinsics == pytest.approx((fx / 2, fy / 2, cx / 2, cy / 2), abs=1.0)
        assert (capture.depth > 0).mean() > 0.5


def test_align_to_color(frames: Frames, tmp_path: Path) -> None:
    frame = frames[0]
    path = write_recording(tmp_path / "rgbd.db3", [frame.depth_mm] * 2, _k(frame),
                           colors=[frame.rgb] * 2)
    with RealSenseSource(playback=path, align_to_color=True) as source:
        captures = list(source.frames())
    assert len(captures) == 2
    for capture in captures:
        assert capture.intrinsics == pytest.approx(_k(frame))
        assert capture.color is not None
        np.testing.assert_array_equal(capture.color, frame.rgb)
        # Identity extrinsics and equal intrinsics: the aligned depth is the recorded one but
        # for pixels the reprojection rounds away at depth edges.
        same = capture.depth == frame.depth_mm
        assert same.mean() > 0.85
    with RealSenseSource(playback=path) as source:
        assert next(source.frames()).color is None


def test_align_needs_a_colour_stream(recording: Path) -> None:
    with pytest.raises(RealSenseError, match="depth and colour"):
        RealSenseSource(playback=recording, align_to_color=True).start()


def test_missing_and_wrong_files(tmp_path: Path, recording: Path,
                                 capsys: Capsys) -> None:
    with pytest.raises(RealSenseError, match="no such recording"):
        RealSenseSource(playback=tmp_path / "nope.db3").start()
    renamed = tmp_path / "renamed.bag"
    renamed.write_bytes(recording.read_bytes())
    with pytest.raises(RealSenseError, match=r"rename it to \.db3"):
        RealSenseSource(playback=renamed).start()
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n\x00\x01")
    with pytest.raises(RealSenseError, match="cannot read the recording"):
        RealSenseSource(playback=broken).start()
    text = tmp_path / "frames.txt"
    text.write_text("not a recording")
    with pytest.raises(RealSenseError, match=r"\.bag or \.db3"):
        RealSenseSource(playback=text).start()
    with pytest.raises(RealSenseError, match="not a file"):
        RealSenseSource(playback=tmp_path).start()

    assert main(["--playback", str(tmp_path / "nope.db3")]) == 1
    assert "no such recording" in capsys.readouterr().err
    bad_pose = tmp_path / "pose.npy"
    np.save(bad_pose, np.ones((4, 4)))
    assert main(["--playback", str(recording), "--camera-pose", str(bad_pose)]) == 1
    assert "not a rigid transform" in capsys.readouterr().err
    assert main(["--playback", str(recording), "--rerun", "nowhere"]) == 1
    assert "--rerun" in capsys.readouterr().err


def test_unreachable_server_is_an_error(recording: Path, capsys: Capsys) -> None:
    from graspd.process import free_port

    argv = ["--address", f"127.0.0.1:{free_port()}", "--playback", str(recording),
            "--rpc-timeout", "2"]
    assert main(argv) == 1
    assert "UNAVAILABLE" in capsys.readouterr().err


def test_no_camera_is_a_clear_error() -> None:
    if len(rs.context().query_devices()):
        pytest.skip("a RealSense camera is connected")
    with pytest.raises(RealSenseError, match="no RealSense camera connected"):
        RealSenseSource().start()
    with pytest.raises(ValueError, match="decimation"):
        RealSenseSource(decimation=9)


def test_write_recording_checks_its_input(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"\.db3 files only"):
        write_recording(tmp_path / "x.bag", [np.zeros((4, 4), np.uint16)], (1, 1, 2, 2))
    with pytest.raises(ValueError, match="same shape"):
        write_recording(tmp_path / "x.db3", [np.zeros((4, 4)), np.zeros((4, 5))], (1, 1, 2, 2))


