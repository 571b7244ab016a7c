"""stpotr.skeletons: every format's documented joint order maps to the model's 17 joints, with the
axis and unit conventions (synthetic poses built by joint name; no registry ships these formats'
samples)."""

from __future__ import annotations

import numpy as np
import pytest

import stpotr
from stpotr import skeletons
from stpotr.skeleton import JOINT_NAMES

# A z-up standing body (metres) in the model's joints, facing +x.
BODY = {
    "Hip": [0.0, 0.0, 0.95], "RHip": [0.0, -0.12, 0.93], "RKnee": [0.02, -0.13, 0.5],
    "RFoot": [0.0, -0.13, 0.08], "LHip": [0.0, 0.12, 0.93], "LKnee": [0.02, 0.13, 0.5],
    "LFoot": [0.0, 0.13, 0.08], "Spine": [0.0, 0.0, 1.2], "Thorax": [0.0, 0.0, 1.45],
    "Neck": [0.08, 0.0, 1.58], "Head": [0.02, 0.0, 1.72], "LShoulder": [0.0, 0.18, 1.43],
    "LElbow": [0.0, 0.2, 1.15], "LWrist": [0.05, 0.2, 0.9], "RShoulder": [0.0, -0.18, 1.43],
    "RElbow": [0.0, -0.2, 1.15], "RWrist": [0.05, -0.2, 0.9],
}  # fmt: skip


def source_pose(fmt: str) -> np.ndarray:
    """The format's joints (J, 3), each placed by its name: the body's joint where the format has
    it, else a point the rules never read (far away, so a wrong index shows)."""
    aliases = {}
    for joint, rule in skeletons.RULES[fmt].items():
        if len(rule) == 1:
            aliases[rule[0][0]] = BODY[joint]
    for joint, rule in skeletons.RULES[fmt].items():  # sources only a mean reads (the ears)
        for name, _ in rule:
            aliases.setdefault(name, BODY[joint])
    pts = []
    for name in skeletons.FORMATS[fmt]:
        pts.append(aliases.get(name, [50.0, 50.0, 50.0]))
    return np.asarray(pts, dtype=np.float64)


def expected(fmt: str, src: np.ndarray) -> np.ndarray:
    names = skeletons.FORMATS[fmt]
    out = np.zeros((17, 3))
    for j, joint in enumerate(JOINT_NAMES):
        for name, w in skeletons.RULES[fmt][joint]:
            out[j] += w * src[names.index(name)]
    return out


@pytest.mark.parametrize("fmt", sorted(skeletons.FORMATS))
def test_each_format_maps_by_its_documented_joint_names(fmt: str) -> None:
    src = source_pose(fmt)
    # Joints named outright land where the body has them; every rule reads real joints only.
    joints, conf = skeletons.Adapter(fmt)(src)
    assert joints.shape == (17, 3) and (conf == 1.0).all()
    np.testing.assert_allclose(joints, expected(fmt, src), atol=1e-12)
    assert np.abs(joints).max() < 10.0, "a rule read a joint it should not"
    direct = [j for j, n in enumerate(JOINT_NAMES) if len(skeletons.RULES[fmt][n]) == 1 and n != "Head"]
    for j in direct:
        if fmt.startswith("smpl") and JOINT_NAMES[j] == "Neck":
            continue  # SMPL's Neck/Nose is its head joint
        np.testing.assert_allclose(joints[j], BODY[JOINT_NAMES[j]], atol=1e-12)
    # Every model joint has a rule; weights sum to one.
    for rule in skeletons.RULES[fmt].values():
        assert sum(w for _, w in rule) == pytest.approx(1.0)
        assert all(n in skeletons.FORMATS[fmt] for n, _ in rule)


def test_mediapipe_midpoints_and_the_camera_frame() -> None:
    names = skeletons.FORMATS["mediapipe"]
    src = np.zeros((33, 3))
    world = {"left_hip": [0, 0.1, 1.0], "right_hip": [0, -0.1, 1.0], "left_shoulder": [0, 0.2, 1.5]}
    world["right_shoulder"] = [0, -0.2, 1.5]
    for n, p in world.items():
        src[names.index(n)] = p
    joints, _ = skeletons.Adapter("mediapipe")(src)
    np.testing.assert_allclose(joints[0], [0, 0, 1.0])  # Hip: the hips' midpoint
    np.testing.assert_allclose(joints[8], [0, 0, 1.5])  # Thorax: the shoulders'
    np.testing.assert_allclose(joints[7], [0, 0, 1.25])  # Spine: midway
    # The same body seen by a camera (x right, y down, z forward), in millimetres, 3 m away.
    cam = np.stack([-src[:, 1], -src[:, 2], src[:, 0] + 3.0], -1) * 1000.0
    back, _ = skeletons.Adapter("mediapipe", up="-y", units="mm")(cam)
    np.testing.assert_allclose(back, joints + [3.0, 0.0, 0.0], atol=1e-9)
    # A world-from-camera transform does the same with the offset removed.
    m = np.eye(4)
    m[:3, :3] = skeletons._TURN["-y"]
    m[0, 3] = -3.0
    placed, _ = skeletons.Adapter("mediapipe", units="mm", world_from_camera=m)(cam)
    np.testing.assert_allclose(placed, joints, atol=1e-9)
    # y-up (x right, z towards the viewer): z-up with the body's height kept.
    yup = np.stack([src[:, 0], src[:, 2], -src[:, 1]], -1)
    np.testing.assert_allclose(skeletons.Adapter("mediapipe", up="+y")(yup)[0], joints, atol=1e-12)


def test_missing_sources_make_missing_joints_that_the_tracker_fills() -> None:
    src = source_pose("azure_kinect")
    conf = np.ones(32)
    conf[skeletons.FORMATS["azure_kinect"].index("WRIST_LEFT")] = 0.1
    src[skeletons.FORMATS["azure_kinect"].index("KNEE_RIGHT")] = np.nan
    joints, jc = skeletons.Adapter("azure_kinect")(src, conf)
    gone = [JOINT_NAMES.index("LWrist"), JOINT_NAMES.index("RKnee")]
    assert np.isnan(joints[gone]).all() and (jc[gone] == 0).all()
    assert np.isfinite(np.delete(joints, gone, 0)).all()
    tracker = stpotr.Tracker()
    for k in range(tracker.predictor.history_frames):
        assert tracker.push(k * 0.1, joints + [0.1 * k, 0, 0], jc).filled == 2
    assert np.isfinite(tracker.predict().joints).all()
    # Batches of frames convert at once.
    many, _ = skeletons.Adapter("azure_kinect")(np.stack([src, src]))
    assert many.shape == (2, 17, 3)


def test_bad_arguments_say_what_is_wrong() -> None:
    with pytest.raises(ValueError, match="unknown skeleton format"):
        skeletons.Adapter("kinect_v1")
    with pytest.raises(ValueError, match="up must be"):
        skeletons.Adapter("coco17", up="x")
    with pytest.raises(ValueError, match="units must be"):
        skeletons.Adapter("coco17", units="in")
    with pytest.raises(ValueError, match="4 x 4"):
        skeletons.Adapter("coco17", world_from_camera=np.eye(3))
    with pytest.raises(ValueError, match=r"\(\.\.\., 17, 3\)"):
        skeletons.Adapter("coco17")(np.zeros((18, 3)))
    with pytest.raises(ValueError, match="confidence must have shape"):
        skeletons.Adapter("coco17")(np.zeros((17, 3)), np.ones(3))
    with pytest.raises(ValueError, match="min_confidence"):
        skeletons.Adapter("coco17", min_confidence=float("nan"))
    # Finite input never comes out non-finite: it raises instead.
    far = np.eye(4)
    far[0, 3] = 1e308
    with pytest.raises(ValueError, match="overflow"):
        skeletons.Adapter("coco17", world_from_camera=far)(np.full((17, 3), 1e308))
