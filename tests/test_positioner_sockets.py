"""Socket poses on a positioner: the positioner's encoder noise ([positioner] noise_sigma) in their 3-D noise."""

from __future__ import annotations

import numpy as np

from graphcal.data.dataset import Dataset
from graphcal.estimation.graph import build_problem, values_from_vector
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.solve import solve
from graphcal.robot.files import load_robot
from graphcal.robot.positioner import load_positioner
from graphcal.simulation.reach import reach_socket

ROBOT_NOISE, POSITIONER_NOISE = 1e-5, 3e-4  # rad: the positioner's readings dominate the socket's position


def _socket_dataset(positioner_noise: float | None, n_stations: int = 40, per_station: int = 3) -> Dataset:
    """The IRB 6640's ball seated in a socket on positioner2 (its placement and first joint off nominal) at
    ``n_stations`` random stations, ``per_station`` poses each, the readings noisy; the experiment declares
    ``positioner_noise`` (None: no noise_sigma)."""
    rng = np.random.default_rng(5)
    model, pos = load_robot("irb6640"), load_positioner("positioner2")
    off = {"pos_a1": 1e-3, "pos_x": 2e-3, "pos_rx": 1e-3}
    true = pos.with_parameters({n: pos.value(n) + v for n, v in off.items()})
    stations = np.column_stack([rng.uniform(-0.4, 0.4, n_stations), rng.uniform(-1.5, 1.5, n_stations)])
    q = np.vstack([reach_socket(model, model, true.fixture_points(e[None], (0.15, 0.0, 0.10)).centre[0],
                                per_station, rng, 0.02, 0.0)[0] for e in stations])
    e = np.repeat(stations, per_station, axis=0)
    experiment = {"robot": "irb6640", "joints": {"noise_sigma": ROBOT_NOISE},
                  "fixture": [{"id": 0, "centre": [0.15, 0.0, 0.10], "kind": "socket"}],
                  "positioner": {"model": "positioner2",
                                 **({} if positioner_noise is None else {"noise_sigma": positioner_noise})},
                  "parameter_prior": [{"name": "a2", "value": float(model.value("a2")), "sigma": 1e-6}]}
    return Dataset.from_arrays(experiment, q + rng.normal(0.0, ROBOT_NOISE, q.shape), None,
                               e=e + rng.normal(0.0, POSITIONER_NOISE, e.shape), robot=model, path="sockets")


def test_socket_poses_on_a_positioner_carry_its_encoder_noise():
    modelled = solve(_socket_dataset(POSITIONER_NOISE))
    unmodelled = solve(_socket_dataset(None))
    # 120 poses, 360 rows: the reduced chi-square's std is about 0.08
    assert modelled.converged and abs(modelled.reduced_chi2 - 1.0) < 0.25, modelled.reduced_chi2
    assert unmodelled.reduced_chi2 > 1.3, unmodelled.reduced_chi2


def test_the_socket_rows_with_the_positioner_noise_match_finite_differences():
    """The whitened Jacobian (the whitening's own derivative on theta and on the socket point in the last
    frame) against central differences of the whitened residuals, off the solution."""
    ds = _socket_dataset(POSITIONER_NOISE, n_stations=8)
    problem = build_problem(ds, SolveOptions(weak_priors=False, robust="none"))
    x0 = problem.vector_at(problem.initial) + np.random.default_rng(0).normal(0, 1e-3, problem.layout.n_state)
    jac, _ = problem.whitened_jacobian(values_from_vector(problem, x0))
    names = problem.layout.estimated_names
    h = 1e-7
    for name in ("pos_a1", "pos_alpha1", "pos_x", "pos_rx", "fixture0_x", "fixture0_z", "a2", "theta3"):
        c = names.index(name)
        up, down = x0.copy(), x0.copy()
        up[c] += h
        down[c] -= h
        fd = (problem.whitened_jacobian(values_from_vector(problem, up))[1]
              - problem.whitened_jacobian(values_from_vector(problem, down))[1]) / (2 * h)
        np.testing.assert_allclose(jac[:, c], fd, rtol=1e-5, atol=1e-5 * np.max(np.abs(fd)), err_msg=name)
