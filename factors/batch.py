"""Batched per-pose factors: one GTSAM ``CustomFactor`` per pose, one vectorised evaluation per point.

GTSAM calls a Python factor once per factor, so a :class:`PoseBatch`
evaluates *all* its poses in one vectorised pass per linearisation point,
caches the rows, and each factor returns its own. Subclasses say what a
pose's residual is (:class:`factors.sphere.SphereBatch`: the ball on a
sphere; :class:`factors.point.PointBatch`: the ball in a socket).

Variables: a Vector ``theta`` (the model parameters; or a constant), one
Point3 centre per fixture, and optionally a 1-vector radius.
"""

from __future__ import annotations

import functools
from typing import Callable, Mapping

import gtsam
import numpy as np

#: ``point_model(theta) -> (points (N, 3), dpoints/dtheta (N, 3, P))``.
PointModel = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

#: evaluations a batch keeps (LM's current and trial points, and one more)
MEMO_SIZE = 3


class PoseBatch:
    """All poses' constraints, evaluated together and cached.

    Parameters
    ----------
    point_model : PointModel
        Vectorised points and their theta-Jacobian for all N poses.
    theta_key : int or None
        Key of the Vector variable ``theta``; None holds ``theta_value`` constant.
    theta_value : (P,) array, the constant theta when ``theta_key`` is None.
    centre_keys : mapping fixture id -> Point3 key
    fixture_of_pose : (N,) int array, the fixture id of each pose
    radius_key : int or None; None holds ``radius_value`` (m) constant.
    whiten : None, or per pose the factor's whitening: (N,) 1/sigma for
        1-row poses, (N, d, d) W with W^T W = Sigma^-1 for d-row poses. The
        factors then return whitened rows and share one unit noise model
        (:meth:`factors`): one C++ noise model for all
        poses instead of one each, the same cost and the same robust loss
        (an M-estimator on a unit model sees the whitened residual).
    """

    #: rows per pose (residual dimension)
    dim = 1
    #: whether the residual depends on the radius variable
    uses_radius = True

    def __init__(
        self,
        point_model: PointModel,
        theta_key: int | None,
        theta_value: np.ndarray,
        centre_keys: Mapping[int, int],
        fixture_of_pose: np.ndarray,
        radius_key: int | None = None,
        radius_value: float = 0.0,
        whiten: np.ndarray | None = None,
    ) -> None:
        self.point_model = point_model
        self.theta_key = theta_key
        self.theta_value = np.asarray(theta_value, dtype=float)
        self.centre_keys = dict(centre_keys)
        self.fixture_of_pose = np.asarray(fixture_of_pose, dtype=int)
        self.radius_key = radius_key if self.uses_radius else None
        self.radius_value = float(radius_value)
        self.whiten = None if whiten is None else np.asarray(whiten, dtype=float)
        self.evaluations = 0
        # the factors' hot-path cache: (theta bytes, {fixture: centre bytes}, radius bytes, residual,
        # d_theta, d_centre, d_radius), one of the memo's entries
        self._cache: tuple | None = None
        self._memo: tuple = ()

    @property
    def n_poses(self) -> int:
        return int(self.fixture_of_pose.size)

    def evaluate(self, points: np.ndarray, jac: np.ndarray, centres: np.ndarray, radius: float):
        """Rows for all poses: an object with residual, d_theta, d_centre, d_radius arrays."""
        raise NotImplementedError

    # --------------------------------------------------------------- state
    def _theta(self, values: gtsam.Values) -> np.ndarray:
        return self.theta_value if self.theta_key is None else values.atVector(self.theta_key)

    def _radius(self, values: gtsam.Values) -> float:
        return self.radius_value if self.radius_key is None else float(values.atVector(self.radius_key)[0])

    def _state(self, values: gtsam.Values) -> tuple:
        """The batch's variables at ``values`` as bytes: (theta, {fixture: centre}, radius); None for a constant."""
        return (
            None if self.theta_key is None else values.atVector(self.theta_key).tobytes(),
            {fid: values.atPoint3(key).tobytes() for fid, key in self.centre_keys.items()},
            None if self.radius_key is None else values.atVector(self.radius_key).tobytes(),
        )

    def _evaluation(self, values: gtsam.Values) -> tuple:
        """(state, rows, whitened rows) at ``values``, evaluated once per state.

        The last :data:`MEMO_SIZE` states are kept: LM alternates between its
        current point and a trial point, and the solver's numpy side (rank and
        step checks, the result) reads the points the factors were evaluated
        at. The arrays are read-only.
        """
        state = self._state(values)
        for entry in self._memo:
            if entry[0] == state:
                return entry
        centres = np.empty((self.n_poses, 3))
        for fid, key in self.centre_keys.items():
            centres[self.fixture_of_pose == fid] = values.atPoint3(key)
        points, jac = self.point_model(self._theta(values))
        self.evaluations += 1
        rows = self.evaluate(points, jac, centres, self._radius(values))
        white = self.whitened(rows)
        for a in (*vars(rows).values(), *white):
            if isinstance(a, np.ndarray):
                a.flags.writeable = False
        entry = (state, rows, white)
        self._memo = (entry, *self._memo[: MEMO_SIZE - 1])
        return entry

    def rows(self, values: gtsam.Values):
        """Every pose's rows at ``values`` (one vectorised pass per state, see :meth:`_evaluation`)."""
        return self._evaluation(values)[1]

    def whitened_rows(self, values: gtsam.Values) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """:meth:`whitened` of :meth:`rows` at ``values``, from the same memo."""
        return self._evaluation(values)[2]

    def whitened(self, rows) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """``rows`` (of :meth:`rows`) as the factors return them: residual (N, d), d_theta (N, d, P),
        d_centre (N, d, 3), d_radius (N, d, 1) or None, each whitened by ``whiten`` when it is set.

        The one place the per-pose whitening is applied: the factors' cache and
        the solver's vectorised whitened Jacobian both read it.
        """
        n, d = self.n_poses, self.dim
        blocks = [rows.residual.reshape(n, d, 1), rows.d_theta.reshape(n, d, -1), rows.d_centre.reshape(n, d, 3),
                  None if rows.d_radius is None else rows.d_radius.reshape(n, d, 1)]
        if self.whiten is not None:
            w = self.whiten
            blocks = [None if b is None else (b * w[:, None, None] if w.ndim == 1 else np.einsum("nij,njp->nip", w, b))
                      for b in blocks]
        return blocks[0][:, :, 0], blocks[1], blocks[2], blocks[3]

    def _refresh(self, values: gtsam.Values) -> tuple:
        """Point the factors' cache at the whitened rows of ``values`` (with the state they belong to)."""
        state, _, white = self._evaluation(values)
        self._cache = (*state, *white)
        return self._cache

    # ------------------------------------------------------------- factors
    def keys_of(self, k: int) -> list[int]:
        """The variable keys of pose k's factor, in Jacobian order."""
        keys = [] if self.theta_key is None else [self.theta_key]
        keys.append(self.centre_keys[int(self.fixture_of_pose[k])])
        if self.radius_key is not None:
            keys.append(self.radius_key)
        return keys

    def factor(self, k: int, noise: gtsam.noiseModel.Base) -> gtsam.CustomFactor:
        """The factor of pose k, returning row k of the batch (:func:`_pose_error` bound to it)."""
        fixture = int(self.fixture_of_pose[k])
        return gtsam.CustomFactor(noise, self.keys_of(k),
                                  functools.partial(_pose_error, self, k, self.centre_keys[fixture], fixture))

    def factors(self, noise: gtsam.noiseModel.Base) -> list[gtsam.CustomFactor]:
        """One factor per pose, all sharing the noise model ``noise`` (a unit model when ``whiten`` is set)."""
        return [self.factor(k, noise) for k in range(self.n_poses)]


def _pose_error(batch: PoseBatch, k: int, ckey: int, fixture: int, this: gtsam.CustomFactor, values: gtsam.Values,
                H: list | None) -> np.ndarray:
    """Pose k's row of ``batch`` at ``values`` (and its Jacobian blocks into ``H``): the factors' hot path.

    The cache is valid for the values it was computed at: every call
    compares this factor's own variables (theta, its centre, the radius)
    with the cached state, byte for byte, and re-evaluates the whole batch
    when any differs. One ``functools.partial`` per factor holds
    (batch, k, centre key, fixture): smaller than a closure per factor.
    """
    c = batch._cache
    tkey, rkey = batch.theta_key, batch.radius_key
    if (
        c is None
        or (tkey is not None and values.atVector(tkey).tobytes() != c[0])
        or values.atPoint3(ckey).tobytes() != c[1][fixture]
        or (rkey is not None and values.atVector(rkey).tobytes() != c[2])
    ):
        c = batch._refresh(values)
    if H is not None:
        if tkey is not None:
            H[0] = c[4][k]
            H[1] = c[5][k]
            if rkey is not None:
                H[2] = c[6][k]
        else:
            H[0] = c[5][k]
            if rkey is not None:
                H[1] = c[6][k]
    return c[3][k]
