"""An independent ball-bar simulator and maximum-likelihood fit for acceptance tests.

Nothing here imports graphcal: the forward kinematics, the sphere projection,
the dataset writer and the identification are written from the thesis
(Collin 2016, appendix A) and the dataset contract
(``docs/dataset-format.md``) alone, using only numpy and scipy.
That makes it a reference graphcal can be checked against without the
check sharing graphcal's own bugs.

Conventions: SI units (m, rad). A DH table is a (6, 4) array of rows
``[a, alpha, d, theta]`` and the link transform is thesis eq. A.1,

    A_i = Rot_z(q_i + theta_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i),

with the tool point (ball centre) at the origin of frame 6.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

#: Nominal ABB IRB140, standard DH, rows [a (m), alpha (rad), d (m), theta (rad)].
NOMINAL_DH = np.array(
    [
        [0.070, -np.pi / 2, 0.352, 0.0],
        [0.360, 0.0, 0.0, -np.pi / 2],
        [0.0, -np.pi / 2, 0.0, 0.0],
        [0.0, -np.pi / 2, 0.380, np.pi],
        [0.0, np.pi / 2, 0.0, 0.0],
        [0.0, 0.0, 0.065, 0.0],
    ]
)

#: Joint limits, rad, shape (6, 2) of (lower, upper).
JOINT_LIMITS = np.deg2rad(
    np.array([(-170, 170), (-65, 85), (-180, 70), (-300, 300), (-120, 120), (-360, 360)], dtype=float)
)

_COLUMN = {"a": 0, "alpha": 1, "d": 2, "theta": 3}

#: Parameters held fixed in the identification (graphcal's default set):
#: not identifiable from one sphere with a known rod (thesis Table 3.1).
FIXED_NAMES = ("alpha6", "d1", "d3", "d5", "theta1", "theta5", "theta6")


def _index(name: str) -> tuple[int, int]:
    """(row, column) of a DH parameter name such as ``'alpha6'``."""
    kind = name.rstrip("0123456789")
    joint = int(name[len(kind) :])
    return joint - 1, _COLUMN[kind]


#: Boolean (6, 4) mask of the 17 free DH entries.
FREE_MASK = np.ones((6, 4), dtype=bool)
for _name in FIXED_NAMES:
    FREE_MASK[_index(_name)] = False
del _name


# ---------------------------------------------------------------- kinematics


def link_transform(a: float, alpha: float, d: float, angle: np.ndarray) -> np.ndarray:
    """Thesis eq. A.1 for an array of joint angles ``angle = q_i + theta_i``: shape (N, 4, 4).

    Rot_z(angle) Trans_z(d) Trans_x(a) Rot_x(alpha), multiplied out:

        [[ct, -st*ca,  st*sa, a*ct],
         [st,  ct*ca, -ct*sa, a*st],
         [ 0,     sa,     ca,    d],
         [ 0,      0,      0,    1]]
    """
    angle = np.asarray(angle, dtype=float)
    ct, st = np.cos(angle), np.sin(angle)
    ca, sa = np.cos(alpha), np.sin(alpha)
    A = np.zeros(angle.shape + (4, 4))
    A[..., 0, 0] = ct
    A[..., 0, 1] = -st * ca
    A[..., 0, 2] = st * sa
    A[..., 0, 3] = a * ct
    A[..., 1, 0] = st
    A[..., 1, 1] = ct * ca
    A[..., 1, 2] = -ct * sa
    A[..., 1, 3] = a * st
    A[..., 2, 1] = sa
    A[..., 2, 2] = ca
    A[..., 2, 3] = d
    A[..., 3, 3] = 1.0
    return A


def forward(dh: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Base-to-frame-6 transform T = A1 A2 ... A6 for each pose: shape (N, 4, 4)."""
    dh = np.asarray(dh, dtype=float)
    q = np.atleast_2d(np.asarray(q, dtype=float))
    T = np.broadcast_to(np.eye(4), (q.shape[0], 4, 4)).copy()
    for i in range(6):
        a, alpha, d, theta = dh[i]
        T = T @ link_transform(a, alpha, d, q[:, i] + theta)
    return T


def tool_point(dh: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Tool point (origin of frame 6) in the base frame, shape (N, 3)."""
    return forward(dh, q)[:, :3, 3]


def sphere_residual(dh: np.ndarray, q: np.ndarray, centre: np.ndarray, rod: float) -> np.ndarray:
    """r_k = ||p(q_k) - c|| - l, shape (N,)."""
    return np.linalg.norm(tool_point(dh, q) - np.asarray(centre, dtype=float), axis=1) - rod


def residual_joint_gradient(
    dh: np.ndarray, q: np.ndarray, centre: np.ndarray, rod: float, step: float = 1e-6
) -> np.ndarray:
    """dr_k/dq_j by central finite differences, shape (N, 6)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    grad = np.empty_like(q)
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = step
        grad[:, j] = (sphere_residual(dh, q + dq, centre, rod) - sphere_residual(dh, q - dq, centre, rod)) / (2 * step)
    return grad


def position_error(dh_model: np.ndarray, dh_true: np.ndarray, q: np.ndarray) -> float:
    """RMS over the poses ``q`` of the tool-position error ||p_model(q) - p_true(q)||, m."""
    diff = tool_point(dh_model, q) - tool_point(dh_true, q)
    return float(np.sqrt(np.mean(np.sum(diff**2, axis=1))))


# ---------------------------------------------------------------- simulation


@dataclass
class IndependentSim:
    """A simulated ball-bar run: the truth, the readings, and what the dataset says."""

    dh_true: np.ndarray  # (6, 4) true DH table
    centre_true: np.ndarray  # (3,) true fixture centre, m
    rod_true: float  # true rod length, m (written as known)
    centre_guess: np.ndarray  # (3,) fixture centre as written in experiment.toml
    noise_sigma: float  # joint noise std, rad
    q_true: np.ndarray  # (N, 6) true joint positions (tool exactly on the sphere)
    q_measured: np.ndarray  # (N, 6) readings = q_true + noise
    seed: int
    path: Path | None = None

    def test_poses(self, spread: float = 0.05, seed: int | None = None) -> np.ndarray:
        """Held-out joint configurations near the measured region.

        The true configurations perturbed by ``spread`` rad (std) per joint with
        a fresh generator, clipped to the joint limits; never used in fitting.
        """
        rng = np.random.default_rng(10_000 + self.seed if seed is None else seed)
        q = self.q_true + rng.normal(0.0, spread, self.q_true.shape)
        return np.clip(q, JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])

    def write(self, directory: Path) -> Path:
        """Write ``experiment.toml`` and ``poses.csv`` per the dataset contract; returns the directory."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        centre = ", ".join(repr(float(x)) for x in self.centre_guess)
        toml = (
            "# Written by tests/independent_sim.py (independent of graphcal).\n"
            'robot = "irb140"\n'
            "\n"
            "[ballbar]\n"
            f"rod_length = {float(self.rod_true)!r}\n"
            "rod_length_known = true\n"
            "\n"
            "[joints]\n"
            f"noise_sigma = {float(self.noise_sigma)!r}\n"
            "\n"
            "[[fixture]]\n"
            "id = 0\n"
            f"centre = [{centre}]\n"
        )
        (directory / "experiment.toml").write_text(toml)
        lines = ["q1,q2,q3,q4,q5,q6"]
        lines += [",".join(repr(float(x)) for x in row) for row in self.q_measured]
        (directory / "poses.csv").write_text("\n".join(lines) + "\n")
        self.path = directory
        return directory


def random_true_dh(rng: np.random.Generator, length_std: float = 3e-4, angle_std: float = 5e-4) -> np.ndarray:
    """Nominal DH plus Gaussian errors on the free entries; the fixed entries stay nominal."""
    std = np.array([length_std, angle_std, length_std, angle_std])
    errors = rng.normal(0.0, 1.0, (6, 4)) * std
    return NOMINAL_DH + np.where(FREE_MASK, errors, 0.0)


def project_to_sphere(
    dh: np.ndarray, q: np.ndarray, centre: np.ndarray, rod: float, tol: float = 1e-12, max_iter: int = 60
) -> tuple[np.ndarray, np.ndarray]:
    """Least-norm Newton steps q <- q - r g / (g.g) until |r| < tol.

    Returns (q, converged mask). Each pose moves along the residual's joint
    gradient, the smallest joint change that zeroes the linearised residual.
    """
    q = np.array(q, dtype=float)
    for _ in range(max_iter):
        r = sphere_residual(dh, q, centre, rod)
        if np.all(np.abs(r) < tol):
            break
        g = residual_joint_gradient(dh, q, centre, rod)
        q -= (r / np.sum(g * g, axis=1))[:, None] * g
    return q, np.abs(sphere_residual(dh, q, centre, rod)) < tol


def simulate(
    seed: int,
    n_poses: int = 300,
    noise_sigma: float = 1e-4,
    margin: float = np.deg2rad(3.0),
    centre_error: float = 3e-3,
) -> IndependentSim:
    """A true robot on a ball-bar and ``n_poses`` noisy joint readings, all from ``seed``.

    Joint vectors are drawn uniformly inside the joint limits (less ``margin``),
    those whose true tool point lies within 4 cm of the sphere are kept and
    projected onto it by :func:`project_to_sphere`; a projected pose is
    accepted if it is on the sphere to 1e-10 m, inside the limits with the
    margin, and away from the wrist singularity (|q5| > 0.15 rad). The wrist
    joints q4, q5, q6 are uniform over their ranges, so tool orientations vary.
    """
    rng = np.random.default_rng(seed)
    dh_true = random_true_dh(rng)
    centre_true = np.array([0.45, 0.0, 0.15]) + rng.normal(0.0, 5e-3, 3)
    rod_true = 0.245 + float(rng.normal(0.0, 1e-3))
    centre_guess = centre_true + rng.normal(0.0, centre_error, 3)

    lower, upper = JOINT_LIMITS[:, 0] + margin, JOINT_LIMITS[:, 1] - margin
    accepted: list[np.ndarray] = []
    count = 0
    for _ in range(200):
        cand = rng.uniform(lower, upper, (20_000, 6))
        near = np.abs(sphere_residual(dh_true, cand, centre_true, rod_true)) < 0.04
        cand = cand[near]
        if len(cand) == 0:
            continue
        q, ok = project_to_sphere(dh_true, cand, centre_true, rod_true)
        ok &= np.all((q >= lower) & (q <= upper), axis=1)
        ok &= np.abs(q[:, 4]) > 0.15
        accepted.append(q[ok])
        count += int(ok.sum())
        if count >= n_poses:
            break
    q_true = np.concatenate(accepted)[:n_poses]
    if len(q_true) < n_poses:
        raise RuntimeError(f"only {len(q_true)} of {n_poses} poses found on the sphere")
    assert np.max(np.abs(sphere_residual(dh_true, q_true, centre_true, rod_true))) < 1e-10

    q_measured = q_true + rng.normal(0.0, noise_sigma, q_true.shape)
    return IndependentSim(
        dh_true=dh_true,
        centre_true=centre_true,
        rod_true=rod_true,
        centre_guess=centre_guess,
        noise_sigma=noise_sigma,
        q_true=q_true,
        q_measured=q_measured,
        seed=seed,
    )


# ---------------------------------------------------------------- ML fit


@dataclass
class MLFit:
    dh: np.ndarray  # (6, 4) identified DH table, fixed entries at nominal
    centre: np.ndarray  # (3,) identified fixture centre
    cost: float  # 0.5 * sum of squared whitened residuals
    success: bool
    nfev: int


def ml_fit(
    q: np.ndarray,
    noise_sigma: float,
    rod: float,
    centre_guess: np.ndarray,
    dh_start: np.ndarray = NOMINAL_DH,
) -> MLFit:
    """Maximum-likelihood identification with scipy's least_squares.

    Unknowns: the 17 free DH entries (``FREE_MASK``) and the fixture centre;
    the rod length is known and held fixed. Residual per pose
    ``(||p(q_k) - c|| - l) / sigma_k`` with the joint noise propagated,
    ``sigma_k^2 = sum_j (dr_k/dq_j)^2 noise_sigma^2``, re-evaluated at the
    current parameters. Starts at ``dh_start`` and ``centre_guess``.
    """
    q = np.asarray(q, dtype=float)
    dh_start = np.asarray(dh_start, dtype=float)

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dh = dh_start.copy()
        dh[FREE_MASK] = x[:-3]
        return dh, x[-3:]

    def whitened(x: np.ndarray) -> np.ndarray:
        dh, centre = unpack(x)
        r = sphere_residual(dh, q, centre, rod)
        g = residual_joint_gradient(dh, q, centre, rod)
        sigma = noise_sigma * np.sqrt(np.sum(g * g, axis=1))
        return r / sigma

    x0 = np.concatenate([dh_start[FREE_MASK], np.asarray(centre_guess, dtype=float)])
    sol = least_squares(whitened, x0, method="trf", x_scale="jac", ftol=1e-14, xtol=1e-14, gtol=1e-14, max_nfev=2000)
    dh, centre = unpack(sol.x)
    return MLFit(dh=dh, centre=centre, cost=float(sol.cost), success=bool(sol.success), nfev=int(sol.nfev))
