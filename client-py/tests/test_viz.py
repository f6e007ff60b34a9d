"""The ``--rerun`` forms shared with the server, and the gripper drawn from reported geometry."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from graspd.client import GripperGeometry
from graspd.viz import RerunTarget, gripper_strips, parse_rerun_target

FRANKA = GripperGeometry(
    name="franka_hand", max_width=0.08, min_width=0.0, finger_length=0.045, finger_width=0.02,
    finger_thickness=0.01, palm_depth=0.06, palm_width=0.068, palm_length=0.204,
    flange_to_tcp=0.1034, tcp_to_fingertip=0.0108,
)


def test_the_server_forms_parse_alike() -> None:
    assert parse_rerun_target("off") == RerunTarget("off")
    assert parse_rerun_target("") == RerunTarget("off")
    assert not parse_rerun_target("off").on
    assert parse_rerun_target("save:/tmp/x") == RerunTarget("save", "/tmp/x")
    url = "rerun+http://127.0.0.1:9876/proxy"
    assert parse_rerun_target(f"connect:{url}") == RerunTarget("connect", url)


def test_the_python_additions() -> None:
    assert parse_rerun_target("connect:127.0.0.1:9876") == RerunTarget(
        "connect", "rerun+http://127.0.0.1:9876/proxy")
    assert parse_rerun_target("connect") == RerunTarget("connect", "")
    assert parse_rerun_target("spawn") == RerunTarget("spawn")


@pytest.mark.parametrize("text", ["save:", "connect:", "tcp:1", "nowhere", "spawn:x", "off:x"])
def test_other_forms_name_the_accepted_ones(text: str) -> None:
    with pytest.raises(ValueError, match="expected off, save:DIR, connect:ADDR"):
        parse_rerun_target(text)


def test_save_writes_into_a_folder_or_names_the_file(tmp_path: Path) -> None:
    into = parse_rerun_target(f"save:{tmp_path}").save_path("graspd-realsense")
    assert into.parent == tmp_path
    assert into.name.startswith("graspd-realsense-") and into.suffix == ".rrd"
    named = parse_rerun_target(f"save:{tmp_path / 'grasps.rrd'}").save_path("graspd-realsense")
    assert named == tmp_path / "grasps.rrd"


def test_gripper_strips_follow_the_grasp_frame_and_geometry() -> None:
    pose = np.eye(4)
    pose[:3, :3] = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]  # approach (x) along world -z
    pose[:3, 3] = [0.1, 0.2, 0.3]
    jaw, stem = gripper_strips(pose, width=0.04, depth=0.01, gripper=FRANKA)
    # Fingertips 1 cm past the contacts, on the fingers' mid-planes (20 + 5 mm off centre).
    np.testing.assert_allclose(jaw[0], [0.1, 0.175, 0.29])
    np.testing.assert_allclose(jaw[3], [0.1, 0.225, 0.29])
    # The finger's base on the palm, finger_length back; the stem palm_depth further.
    np.testing.assert_allclose(jaw[1], [0.1, 0.175, 0.335])
    np.testing.assert_allclose(stem[0], [0.1, 0.2, 0.335])
    np.testing.assert_allclose(stem[1], [0.1, 0.2, 0.395])


def test_gripper_strips_scale_with_the_gripper() -> None:
    longer = replace(FRANKA, name="custom", finger_length=0.09)
    jaw, _ = gripper_strips(np.eye(4), width=0.04, depth=0.0, gripper=longer)
    np.testing.assert_allclose(jaw[1], [-0.09, -0.025, 0.0])
