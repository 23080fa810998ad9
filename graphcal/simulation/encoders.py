"""What the simulated encoders and torque readings see beyond noise: quantisation, the direction of approach.

:func:`quantise` rounds readings to the encoders' resolution (thesis 4.3), whose variance the
noise model adds (``[joints] quantum``); :func:`approach_signs` gives the sign of each
joint's last motion along a path of fine points, with which a joint at rest holds its stiction.
"""

from __future__ import annotations

import numpy as np


def quantise(q: np.ndarray, quantum: float) -> np.ndarray:
    """Encoder readings rounded to multiples of ``quantum`` (rad): a reading that resolves only ``quantum``
    (the thesis 4.3: 0.01 deg, 175 urad, on the IRB 140) errs uniformly by up to half of it, variance
    ``quantum**2 / 12`` (``[joints] quantum`` adds it to the noise model)."""
    return np.round(np.asarray(q, dtype=float) / quantum) * quantum


def approach_signs(path: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """The sign of each joint's last motion on arriving at every point of ``path`` (M, n) rad, visited in
    order from ``start`` (n,) (default: the first point, whose sign is then 0, not known): +1 or -1, kept
    through points where a joint does not move; 0 until a joint first moves."""
    q = np.asarray(path, dtype=float)
    previous = q[0] if start is None else np.asarray(start, dtype=float)
    step = np.diff(np.vstack([previous, q]), axis=0)
    out = np.zeros(q.shape, dtype=int)
    last = np.zeros(q.shape[1], dtype=int)
    for k, d in enumerate(step):
        last = np.where(d != 0, np.sign(d).astype(int), last)
        out[k] = last
    return out
