"""Python-side overhead of `stpotr.Predictor.predict` and `stpotr.predict` (not a test).

Times the wrapper around a stand-in model that returns a fixed array, so only the Python work
(shape/dtype checks, conversion, building the `Prediction`) is measured, then the real call.

    python benches/python_overhead.py
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

import stpotr
import stpotr.predictor as sp


def per_call_us(f: Callable[[], object], n: int = 20000) -> float:
    for _ in range(300):
        f()
    t = time.perf_counter_ns()
    for _ in range(n):
        f()
    return (time.perf_counter_ns() - t) / n / 1e3


# The row `benches/peers.py` checks against its target; the window's shape follows it.
PREDICTOR_F64 = "Predictor.predict overhead, float64"


def overheads() -> dict[str, float]:
    """Microseconds per call: the Python-side work around a stand-in model, then the real calls."""
    real = stpotr.Predictor.load()
    frame = (real.history_frames, 17, 3)
    fixed = real._model.predict(np.zeros((1, *frame)))

    class StandIn:
        n_in, n_out, threads = real.history_frames, real.n_out, 1

        def predict(self, x: np.ndarray) -> np.ndarray:
            return fixed

    fake = sp.Predictor(StandIn(), None)  # type: ignore[arg-type]
    h64 = np.zeros(frame)
    h32 = h64.astype(np.float32)
    shape = f"({real.history_frames},17,3)"  # the frames the bundled default reads
    r = {
        f"{PREDICTOR_F64} {shape}": per_call_us(lambda: fake.predict(h64)),
        f"Predictor.predict overhead, float32 {shape}": per_call_us(lambda: fake.predict(h32)),
    }
    previous = sp._default
    sp._default = fake
    try:
        r[f"stpotr.predict overhead, float64 {shape}"] = per_call_us(lambda: stpotr.predict(h64))
    finally:
        sp._default = previous
    r["Predictor.predict, bundled model (full call)"] = per_call_us(lambda: real.predict(h64), 3000)
    r["_core.Model.predict, bundled model"] = per_call_us(lambda: real._model.predict(h64[None]), 3000)
    return r


def main() -> None:
    for k, v in overheads().items():
        print(f"{k + ':':48} {v:8.2f} us")


if __name__ == "__main__":
    main()
