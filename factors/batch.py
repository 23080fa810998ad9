"""Batched per-pose factors: one GTSAM ``CustomFactor`` per pose, one vectorised evaluation per point.

GTSAM calls a Python factor once per factor, so a :class:`PoseBatch`
evaluates *all* its poses in one vectorised pass per linearisation point,
caches the rows, and each factor returns its own. Subclasses say what a
pose's residual is (:class:`factors.sphere.SphereBatch`: the ball on a
sphere; :class:`factors.point.PointBatch`: the ball in a socket).

Variables: one Vector state ``x``; the model parameters ``theta``, one
centre per fixture and the radius are slices of it (or constants).
"""

from __future__ import annotations

from typing import Callable, Mapping

import gtsam
import numpy as np

#: ``point_model(theta, part) -> (points (n, 3), dpoints/dtheta (n, 3, P))`` of the poses ``part``
#: (a slice of the batch's N poses, n of them).
#: ``point_model(theta, part) -> (points (M, 3) m, d points / d theta (M, 3, P))`` for the poses ``part``
PointModel = Callable[[np.ndarray, slice], tuple[np.ndarray, np.ndarray]]

#: ``noise_model(theta, part, points, centres) -> (w, dw/dtheta, dw/dcentre)``: the whitening of the poses
#: ``part`` at ``theta`` (their points (n, 3) and centres (n, 3) given), (n,) 1/sigma or (n, d, d) W, with its
#: derivatives (n, P) and (n, 3), or (n, d, d, P) and (n, d, d, 3); a derivative may be None (zero). With a
#: :data:`FixtureModel` it may return a fourth array, the whitening's own derivative on the centre columns
#: (n, 3) beyond what it has through the centres (a moving fixture whose own readings are noisy)
NoiseModel = Callable[[np.ndarray, slice, np.ndarray, np.ndarray],
                      tuple[np.ndarray, np.ndarray | None, np.ndarray | None]]

#: ``fixture_model(theta, local, part) -> (centres (n, 3), d centres / d theta (n, 3, P), d centres / d local
#: (n, 3, 3))``: where the fixture centres of the poses ``part`` are when they move with theta and the
#: pose (a positioner carrying the gimbal), from the centres' own state columns ``local`` (n, 3)
FixtureModel = Callable[[np.ndarray, np.ndarray, slice], tuple[np.ndarray, np.ndarray, np.ndarray]]

#: poses evaluated at a time: bounds the kinematics' temporaries (about 2.4 KB per pose) whatever N is
CHUNK = 2048

class PoseBatch:
    """All poses' constraints, evaluated together and cached.

    The factors share one Vector variable ``key``, the state ``x`` (size
    ``n_state``): theta, the fixture centres and the radius are slices of it
    (or constants). One key per factor is the cheapest a ``CustomFactor`` gets:
    measured on GTSAM 4.3, 1.5 us per error call and 2.9 us per linearisation
    with one key, 2.3 and 5.4 us with three (theta, a Point3 centre, the radius).

    Parameters
    ----------
    point_model : PointModel
        Vectorised points and their theta-Jacobian for all N poses.
    key : int
        Key of the Vector state variable.
    n_state : int
        Size of the state.
    theta_cols : slice or None
        Where theta sits in the state; None holds ``theta_value`` constant.
    theta_value : (P,) array, the constant theta when ``theta_cols`` is None.
    centre_cols : mapping fixture id -> first state column of its centre (x, y, z; m)
    fixture_of_pose : (N,) int array, the fixture id of each pose
    radius_col : int or None; None holds ``radius_value`` (m) constant.
    whiten : None, or per pose the factor's whitening: (N,) 1/sigma for
        1-row poses, (N, d, d) W with W^T W = Sigma^-1 for d-row poses. The
        factors then return whitened rows and share one unit noise model
        (:meth:`factors`): one C++ noise model for all
        poses instead of one each, the same cost and the same robust loss
        (an M-estimator on a unit model sees the whitened residual).
    noise_model : None, or a :data:`NoiseModel` giving the whitening at the
        current state instead of a constant ``whiten``: the rows are then
        ``W(x) r(x)`` with Jacobian ``W dr/dx + (dW/dx) r``, and
        :attr:`whiten` is the whitening of the last evaluation.
    fixture_model : None, or a :data:`FixtureModel`: each pose's centre is then
        ``c(theta, local)`` of the centre columns ``local`` (a fixture that moves
        with the pose), and the rows on theta and on the centre columns follow
        by the chain rule (``dr/dtheta += dr/dc dc/dtheta``,
        ``dr/dlocal = dr/dc dc/dlocal``, the whitening's derivatives likewise).
    """

    #: rows per pose (residual dimension)
    dim = 1
    #: whether the residual depends on the radius
    uses_radius = True

    def __init__(
        self,
        point_model: PointModel,
        key: int,
        n_state: int,
        theta_cols: slice | None,
        theta_value: np.ndarray,
        centre_cols: Mapping[int, int],
        fixture_of_pose: np.ndarray,
        radius_col: int | None = None,
        radius_value: float = 0.0,
        whiten: np.ndarray | None = None,
        noise_model: NoiseModel | None = None,
        fixture_model: FixtureModel | None = None,
    ) -> None:
        self.point_model = point_model
        self.key = key
        self.n_state = int(n_state)
        self.theta_cols = theta_cols
        self.theta_value = np.asarray(theta_value, dtype=float)
        self.centre_cols = dict(centre_cols)
        self.fixture_of_pose = np.asarray(fixture_of_pose, dtype=int)
        self.radius_col = radius_col if self.uses_radius else None
        self.radius_value = float(radius_value)
        self.whiten = None if whiten is None else np.asarray(whiten, dtype=float)
        self.noise_model = noise_model
        self.fixture_model = fixture_model
        self.evaluations = 0
        # the one evaluation kept: (state bytes, residual (N, d), whitened residual (N, d), whitened state rows
        # (N, d, n_state), the Values it was made at). LM evaluates each point once and linearises at it when
        # it accepts it; the solver's numpy side reads the last accepted point (one more evaluation after a
        # rejected last trial).
        self._memo: tuple | None = None

    @property
    def n_poses(self) -> int:
        return int(self.fixture_of_pose.size)

    def evaluate(self, points: np.ndarray, jac: np.ndarray, centres: np.ndarray, radius: float):
        """Rows for all poses: an object with residual, d_theta, d_centre, d_radius arrays."""
        raise NotImplementedError

    # --------------------------------------------------------------- state
    def _evaluation(self, values: gtsam.Values) -> tuple:
        """(state bytes, residual (N, d), whitened residual (N, d), whitened state rows (N, d, n_state)) at
        ``values``, evaluated once per state and kept until the state changes.

        The factors and the solver's numpy side (rank and step checks, the
        result) read the same evaluation. The arrays are read-only; nothing
        else of an evaluation is kept.
        """
        x = values.atVector(self.key)
        state = x.tobytes()
        if self._memo is not None and self._memo[0] == state:  # the same state in other Values: check those next
            self._memo = (*self._memo[:4], _stamp(values, x))
            return self._memo
        self._memo = None  # the old point's arrays go before the new ones are made
        theta = self.theta_value if self.theta_cols is None else x[self.theta_cols]
        radius = self.radius_value if self.radius_col is None else float(x[self.radius_col])
        centres = np.empty((self.n_poses, 3))
        for fid, c in self.centre_cols.items():
            centres[self.fixture_of_pose == fid] = x[c : c + 3]
        n, d = self.n_poses, self.dim
        residual, white, full = np.empty((n, d)), np.empty((n, d)), np.zeros((n, d, self.n_state))
        if self.noise_model is not None:
            self.whiten = np.empty((n,) if d == 1 else (n, d, d))
        for start in range(0, n, CHUNK):
            part = slice(start, min(n, start + CHUNK))
            points, jac = self.point_model(theta, part)
            at, moved = centres[part], None
            if self.fixture_model is not None:
                at, dc_theta, dc_local = self.fixture_model(theta, at, part)
                moved = (dc_theta, dc_local)
            rows = self.evaluate(points, jac, at, radius)
            if moved is not None:
                rows = _carried(rows, d, *moved)
            residual[part] = np.reshape(rows.residual, (-1, d))
            if self.noise_model is not None:
                out = self.noise_model(theta, part, points, at)
                self.whiten[part], dw_theta, dw_centre = out[:3]
                if moved is not None and dw_centre is not None:
                    dw_theta, dw_centre = _carried_whitening(dw_theta, dw_centre, *moved)
                if len(out) > 3 and out[3] is not None:
                    dw_centre = out[3] if dw_centre is None else dw_centre + out[3]
            white[part] = self.whiten_rows(residual[part, :, None], part)[:, :, 0]
            full[part] = self.whiten_rows(self._state_rows(rows, part), part)
            if self.noise_model is not None:
                full[part] += self._whitening_rows(residual[part], dw_theta, dw_centre, part)
        self.evaluations += 1
        for a in (residual, white, full):
            a.flags.writeable = False
        self._memo = (state, residual, white, full, _stamp(values, x))
        return self._memo

    def _state_rows(self, rows, part: slice) -> np.ndarray:
        """The Jacobian rows of :meth:`evaluate` for the poses ``part`` on the whole state, (n, d, n_state)."""
        fixture = self.fixture_of_pose[part]
        n, d = fixture.size, self.dim
        full = np.zeros((n, d, self.n_state))
        if self.theta_cols is not None:
            full[:, :, self.theta_cols] = rows.d_theta.reshape(n, d, -1)
        d_centre = rows.d_centre.reshape(n, d, 3)
        for fid, c in self.centre_cols.items():
            sel = fixture == fid
            full[sel, :, c : c + 3] = d_centre[sel]
        if self.radius_col is not None:
            full[:, :, self.radius_col] = rows.d_radius.reshape(n, d)
        return full

    def _whitening_rows(self, residual: np.ndarray, dw_theta: np.ndarray | None, dw_centre: np.ndarray | None,
                        part: slice) -> np.ndarray:
        """``(dW/dx) r`` of the poses ``part`` on the whole state, (n, d, n_state): the whitening's own change."""
        n, d = residual.shape

        def times_residual(dw: np.ndarray | None, m: int) -> np.ndarray:
            if dw is None:
                return np.zeros((n, d, m))
            return dw[:, None, :] * residual[:, :, None] if d == 1 else np.einsum("nijm,nj->nim", dw, residual)

        p = self.theta_value.size if self.theta_cols is None else self.theta_cols.stop - self.theta_cols.start
        return self._state_rows(_Rows(times_residual(dw_theta, p), times_residual(dw_centre, 3), np.zeros((n, d))),
                                part)

    def whiten_rows(self, a: np.ndarray, part: slice) -> np.ndarray:
        """Rows (n, d, m) of the poses ``part`` whitened by ``whiten`` (each pose's 1/sigma or W).

        The one place the per-pose whitening is applied: the factors and the
        solver's vectorised whitened Jacobian both read its result.
        """
        if self.whiten is None:
            return a
        w = self.whiten[part]
        return a * w[:, None, None] if w.ndim == 1 else np.einsum("nij,njp->nip", w, a)

    def residuals(self, values: gtsam.Values) -> np.ndarray:
        """Every pose's residual (N, d) at ``values`` (one vectorised pass per state, see :meth:`_evaluation`)."""
        return self._evaluation(values)[1]

    def whitened_residuals(self, values: gtsam.Values) -> np.ndarray:
        """:meth:`residuals` whitened (N, d), from the same memo."""
        return self._evaluation(values)[2]

    def state_rows(self, values: gtsam.Values) -> tuple[np.ndarray, np.ndarray]:
        """What the factors return at ``values``: whitened residual (N, d) and Jacobian (N, d, n_state)."""
        entry = self._evaluation(values)
        return entry[2], entry[3]

    # ------------------------------------------------------------- factors
    def factor(self, k: int, noise: gtsam.noiseModel.Base, keys: gtsam.KeyVector | None = None
               ) -> gtsam.CustomFactor:
        """The factor of pose k on the state, returning row k of the batch (a :class:`_PoseError`)."""
        return gtsam.CustomFactor(noise, gtsam.KeyVector([self.key]) if keys is None else keys, _PoseError(self, k))

    def factors(self, noise: gtsam.noiseModel.Base) -> list[gtsam.CustomFactor]:
        """One factor per pose, all sharing the noise model ``noise`` (a unit model when ``whiten`` is set) and
        one ``KeyVector`` (a Python list converted per factor costs 0.2 us more each)."""
        keys = gtsam.KeyVector([self.key])
        return [self.factor(k, noise, keys) for k in range(self.n_poses)]


class _Rows:
    """Jacobian rows in the form :meth:`PoseBatch._state_rows` reads (d_theta, d_centre, d_radius)."""

    __slots__ = ("d_theta", "d_centre", "d_radius", "residual")

    def __init__(self, d_theta: np.ndarray, d_centre: np.ndarray, d_radius: np.ndarray) -> None:
        self.d_theta, self.d_centre, self.d_radius = d_theta, d_centre, d_radius


def _carried(rows, d: int, dc_theta: np.ndarray, dc_local: np.ndarray) -> _Rows:
    """Rows on theta and the centre columns of poses whose centre moves (``c(theta, local)``), by the chain rule."""
    n = dc_theta.shape[0]
    d_centre = np.reshape(rows.d_centre, (n, d, 3))
    d_theta = np.reshape(rows.d_theta, (n, d, -1)) + np.einsum("ndi,nip->ndp", d_centre, dc_theta)
    out = _Rows(d_theta, np.einsum("ndi,nij->ndj", d_centre, dc_local),
                np.zeros((n, d)) if rows.d_radius is None else np.reshape(rows.d_radius, (n, d)))
    out.residual = rows.residual
    return out


def _carried_whitening(dw_theta: np.ndarray | None, dw_centre: np.ndarray, dc_theta: np.ndarray,
                       dc_local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The whitening's derivatives on theta and the centre columns when the centre moves with theta."""
    spec = "ni,nip->np" if dw_centre.ndim == 2 else "nabi,nip->nabp"
    via = np.einsum(spec, dw_centre, dc_theta)
    return (via if dw_theta is None else dw_theta + via), np.einsum(spec, dw_centre, dc_local)


def _stamp(values: gtsam.Values, x: np.ndarray) -> gtsam.Values:
    """What the factors compare the next ``values`` with: a copy of ``values``, or empty Values (equal to
    none) when the state has an infinity or a NaN, which ``Values.equals`` does not tell apart (+inf equals
    -inf there); the byte comparison in :meth:`PoseBatch._evaluation` then decides."""
    return gtsam.Values(values) if np.isfinite(x).all() else gtsam.Values()


class _PoseError:
    """Pose k's row of a batch at the values GTSAM passes (and its Jacobian into ``H``): the factors' hot path.

    The batch's evaluation is valid for the state it was computed at: every
    call compares ``values`` with the Values it was made at
    (``gtsam.Values.equals`` with tolerance 0: the same keys, every entry
    IEEE-equal, +0 and -0 alike; 0.33 us against 0.53 us for reading the
    state out to compare its bytes; a state with an infinity or NaN is
    never matched this way, see :func:`_stamp`), and on
    a difference :meth:`PoseBatch._evaluation` compares the state byte for
    byte and re-evaluates the whole batch when that differs. Two slots per factor:
    measured 290 B per factor with the C++ ``CustomFactor``, against 450 B
    for a ``functools.partial`` (whose calls are 0.06 us faster).
    """

    __slots__ = ("batch", "k")

    def __init__(self, batch: PoseBatch, k: int) -> None:
        self.batch, self.k = batch, k

    def __call__(self, this: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        batch = self.batch
        c = batch._memo
        if c is None or not values.equals(c[4], 0.0):
            c = batch._evaluation(values)
        if H is not None:
            H[0] = c[3][self.k]
        return c[2][self.k]
