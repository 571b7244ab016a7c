"""The skeleton and the rate, named once for Python (`src/skeleton.rs` for Rust): 17 joints in
Human3.6M order, their parents, hips and mirror pairs; the 10 Hz rate; the window of the shipped
configs (a loaded model's own `n_in` / `n_out`, `Predictor.history_frames`, is what counts where there is
one)."""

from __future__ import annotations

JOINT_NAMES: tuple[str, ...] = (
    "Hip",
    "RHip",
    "RKnee",
    "RFoot",
    "LHip",
    "LKnee",
    "LFoot",
    "Spine",
    "Thorax",
    "Neck",
    "Head",
    "LShoulder",
    "LElbow",
    "LWrist",
    "RShoulder",
    "RElbow",
    "RWrist",
)
NUM_JOINTS = len(JOINT_NAMES)
PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 9, 8, 11, 12, 8, 14, 15)
MIRROR_PAIRS: tuple[tuple[int, int], ...] = ((1, 4), (2, 5), (3, 6), (11, 14), (12, 15), (13, 16))
FOOT_JOINTS: tuple[int, int] = (3, 6)
HIP, RHIP, LHIP, HEAD = 0, 1, 4, 10
# The rate of every model's history and prediction, and the frames the shipped configs' network
# sees and predicts (`src/skeleton.rs` says the same for Rust). A loaded model's own frames are
# what counts where there is one: `Predictor.history_frames` is the frames a prediction reads (the bundled
# model's 10, its config's `history`), of which the network sees the last `N_IN`.
RATE = 10.0  # Hz
DT = 1.0 / RATE  # s
N_IN, N_OUT = 5, 20


def frame_ahead(seconds: float) -> int:
    """The index of the predicted frame `seconds` ahead (frame 0 is 1 / RATE s ahead)."""
    return round(seconds * RATE) - 1
