"""What a user does first with an installed wheel: import, predict, stream, goal, plan, control.
Run by `.ci/run` in a fresh virtual environment with no Rust toolchain on PATH."""

import shutil
import subprocess
import sys

import numpy as np

import stpotr
from stpotr import follow

assert shutil.which("cargo") is None and shutil.which("rustc") is None, "a Rust toolchain is on PATH"
assert "site-packages" in stpotr.__file__, stpotr.__file__  # the wheel, not a checkout

n = stpotr.Predictor.load().history_frames
walk = np.zeros((n, 17, 3)) + [0.0, 0.0, 1.0]
walk[:, :, 0] += 0.12 * np.arange(n)[:, None]  # 1.2 m/s along x
walk[:, [1, 4], 1] += [[-0.1, 0.1]]  # the hip joints either side
p = stpotr.predict(walk)
assert p.joints.shape == (20, 17, 3) and np.isfinite(p.joints).all()

tracker = stpotr.Tracker()
for k, frame in enumerate(walk):
    tracker.push(0.1 * k, frame)
assert tracker.ready and np.array_equal(tracker.predict().joints, p.joints)

goal = follow.goal_pose(p.joints)
solution = follow.Controller().control(follow.RobotState(0.0, -1.0, 0.0), p.joints)
assert np.isfinite([goal.x, goal.y, solution.command.v, solution.command.omega]).all()

out = subprocess.run([sys.executable, "-m", "stpotr", "--version"], capture_output=True, text=True)
assert out.returncode == 0 and stpotr.__version__ in out.stdout, (out.stdout, out.stderr)
kernels = stpotr._core.kernels()
print(f"smoke test passed: stpotr {stpotr.__version__} from {stpotr.__file__}, kernels {kernels}")
