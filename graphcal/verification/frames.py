"""Best-fit frames of one model against a verification measurement (thesis 5.5).

What is fitted
--------------
The ball-bar never sees the robot's base, so the base frame (measurement
frame <- robot base, a rotation ``R_b`` and translation ``t_b``) is fitted
to the measured positions, **separately for each model**: each model is
judged in the base frame that suits it best, so neither pays for the
other's base (the thesis had to define the base by hand and found that its
definition limited the verification). With ``u`` the marker offset in the
tool frame (zero unless fitted), the prediction of pose k is
``R_b (o_k + R_k u) + t_b`` for the model's tool frame ``(R_k, o_k)``;
``R_b, t_b`` are the least-squares rigid fit (Kabsch), and with
``fit_tool_offset`` ``(R_b, t_b, u)`` are fitted jointly by Gauss-Newton
(``u`` enters linearly; minimum-norm steps where the poses cannot tell
``u`` from ``t_b``, i.e. when the tool orientation hardly changes, which is
noted in the report). Orientations, when measured, do not enter the base
fit; the constant tool (marker) frame rotation ``R_t`` is then the
least-squares rotation average of ``(R_b R_k)^T R_measured,k`` (projection
onto SO(3)), unless it is given: a measured TCP rotation (the markers'
placement on the tool, thesis Fig. 5.9) is used as it is, so that a
misplaced TCP shows in the orientation errors instead of being absorbed
by the fitted ``R_t``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from graphcal.robot.geometry import best_fit_transform

#: Below this spread (s_min / sqrt(N) of the centred tool rotations) a fitted tool offset is poorly determined.
TOOL_OFFSET_SPREAD = 0.05


@dataclass(frozen=True, eq=False)
class FrameFit:
    """The best-fit frames of one model (see "What is fitted" in the module docstring).

    Attributes
    ----------
    rotation : (3, 3) array
        ``R_b``: robot base axes in the measurement frame.
    translation : (3,) array, m
        ``t_b``: robot base origin in the measurement frame.
    tool_offset : (3,) array, m
        ``u``: measured point in the tool frame (zeros unless fitted or given).
    tool_offset_fitted : bool
    tool_offset_spread : float
        Smallest singular value / sqrt(N) of the centred ``R_b R_k`` (0 when the
        tool never re-orients; NaN when ``u`` was not fitted).
    tool_rotation : (3, 3) array or None
        ``R_t``: the measured (marker) frame in the tool frame, when orientations were measured.
    """

    rotation: np.ndarray
    translation: np.ndarray
    tool_offset: np.ndarray
    tool_offset_fitted: bool
    tool_offset_spread: float
    tool_rotation: np.ndarray | None
    #: the base frame was given (measured, thesis 5.5: circle fits of joints 1 and 2), not fitted
    base_measured: bool = False
    #: the tool rotation ``R_t`` was given (a measured TCP rotation), not fitted
    tool_rotation_measured: bool = False

    @property
    def tool_offset_measured(self) -> bool:
        """The tool offset was given (a measured TCP, thesis 5.5: the diodes of Fig. 5.9), not fitted."""
        return not self.tool_offset_fitted and bool(np.any(self.tool_offset))

    @property
    def tool_offset_determined(self) -> bool:
        return not self.tool_offset_fitted or self.tool_offset_spread >= TOOL_OFFSET_SPREAD

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "base_rotation": self.rotation.tolist(),
            "base_rotation_vector": Rotation.from_matrix(self.rotation).as_rotvec().tolist(),
            "base_translation": self.translation.tolist(),
            "tool_offset": self.tool_offset.tolist(),
            "tool_offset_fitted": self.tool_offset_fitted,
            "base_measured": self.base_measured,
            "tool_rotation_measured": self.tool_rotation_measured,
        }
        if self.tool_offset_fitted:
            out["tool_offset_spread"] = self.tool_offset_spread
        if self.tool_rotation is not None:
            out["tool_rotation"] = self.tool_rotation.tolist()
            out["tool_rotation_vector"] = Rotation.from_matrix(self.tool_rotation).as_rotvec().tolist()
        return out


def _skew(v: np.ndarray) -> np.ndarray:
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def project_rotation(m: np.ndarray) -> np.ndarray:
    """The rotation matrix nearest to ``m`` (3, 3) in the Frobenius norm."""
    u, _, vt = np.linalg.svd(m)
    return u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt


def _offset_spread(rotations: np.ndarray, centred: bool) -> float:
    """Smallest singular value / sqrt(N) of the stacked tool rotations (N, 3, 3) that multiply ``u``:
    centred when the base translation is fitted too (then only the rotations' variation tells u from t_b)."""
    a = rotations - rotations.mean(axis=0) if centred else rotations
    return float(np.linalg.svd(a.reshape(-1, 3), compute_uv=False)[-1] / math.sqrt(rotations.shape[0]))


def fit_frames(
    frames: np.ndarray,
    position: np.ndarray,
    rotation: np.ndarray | None = None,
    fit_tool_offset: bool = False,
    tool_offset: Sequence[float] | None = None,
    max_iter: int = 50,
    base: tuple[np.ndarray, np.ndarray] | None = None,
    tool_rotation: np.ndarray | None = None,
) -> FrameFit:
    """Best-fit base frame (and tool offset, tool rotation) of one model.

    Parameters
    ----------
    frames : (N, 4, 4) array
        The model's tool frames at the verification joints (``forward``), m.
    position : (N, 3) array, m
        Measured points, measurement frame.
    rotation : (N, 3, 3) array or None
        Measured orientations, measurement frame.
    fit_tool_offset : bool
        Fit ``u`` jointly with the base frame (Gauss-Newton, minimum-norm steps).
    tool_offset : (3,) m, the known (or starting) ``u``; default zero.
    base : ``(R_b (3, 3), t_b (3,) m)``, a measured base frame, used as it is (no base fit; with
        ``fit_tool_offset`` only ``u`` is fitted, linear least squares).
    tool_rotation : (3, 3), a measured ``R_t`` (the marker frame in the tool frame), used as it is
        with measured orientations instead of their rotation average.
    """
    frames = np.asarray(frames, dtype=float)
    position = np.asarray(position, dtype=float)
    rk, ok = frames[:, :3, :3], frames[:, :3, 3]
    u = np.zeros(3) if tool_offset is None else np.asarray(tool_offset, dtype=float).copy()
    spread = math.nan
    if base is not None:
        rb, t = np.asarray(base[0], dtype=float), np.asarray(base[1], dtype=float)
        if fit_tool_offset:  # position = R_b (o_k + R_k u) + t_b: linear in u
            a = (rb @ rk).reshape(-1, 3)
            u = np.linalg.lstsq(a, (position - ok @ rb.T - t).ravel(), rcond=1e-10)[0]
            spread = _offset_spread(rb @ rk, centred=False)  # nothing to trade u against: the base is known
    else:
        rb, t = best_fit_transform(ok + rk @ u, position)
    if fit_tool_offset and base is None:
        for _ in range(max_iter):
            w = (ok + rk @ u) @ rb.T
            r = (position - w - t).ravel()
            jac = np.empty((position.shape[0], 3, 9))
            jac[:, :, 0:3] = -_skew(w)
            jac[:, :, 3:6] = np.eye(3)
            jac[:, :, 6:9] = rb @ rk
            x = np.linalg.lstsq(jac.reshape(-1, 9), r, rcond=1e-10)[0]
            rb = Rotation.from_rotvec(x[0:3]).as_matrix() @ rb
            t = t + x[3:6]
            u = u + x[6:9]
            if np.linalg.norm(x) < 1e-14:
                break
        spread = _offset_spread(rb @ rk, centred=True)
    measured_rt = tool_rotation is not None and rotation is not None
    if measured_rt:
        rt = np.asarray(tool_rotation, dtype=float)
    elif rotation is not None:
        rt = project_rotation(np.einsum("nji,njk->ik", rb @ rk, np.asarray(rotation, dtype=float)))
    else:
        rt = None
    return FrameFit(rotation=rb, translation=t, tool_offset=u, tool_offset_fitted=fit_tool_offset,
                    tool_offset_spread=spread, tool_rotation=rt, base_measured=base is not None,
                    tool_rotation_measured=measured_rt)

