"""The live estimate takes the recorded poses as arrays and reads no file."""

from __future__ import annotations

import io

import numpy as np

from graphcal.data.dataset import Dataset, Experiment
from graphcal.estimation.live import LiveEstimator
from graphcal.estimation.solve import solve
from graphcal.record.server import RecordServer, live_estimator
from graphcal.record.store import PoseStore
from graphcal.simulation.shadow import SimulationSpec, simulate


def test_the_live_estimate_of_rows_ends_at_the_batch_solve_without_a_directory(tmp_path):
    sim = simulate(SimulationSpec(n_poses=300, seed=7, fixtures=((0.45, 0.1, 0.15), (0.45, -0.1, 0.15))))
    nowhere = tmp_path / "never-made"
    live = LiveEstimator(Experiment.from_mapping(sim.experiment()), path=nowhere)
    order = np.random.default_rng(0).permutation(300)  # both fixtures from the start, as a robot records them
    q, fid = sim.q_measured[order], sim.fixture_id[order]
    estimates = []
    for start in range(0, 300, 50):
        live.add(q[start:start + 50], fid[start:start + 50])
        estimates.append(live.update())
    assert [e.n_poses for e in estimates] == [50, 100, 150, 200, 250, 300]
    assert estimates[-1].per_fixture == {0: 150, 1: 150}
    assert not nowhere.exists() and list(tmp_path.iterdir()) == []
    batch = solve(Dataset.from_arrays(sim.experiment(), q, fid))
    assert estimates[-1].names == batch.names
    assert np.max(np.abs(estimates[-1].estimates - batch.estimates) / batch.stddev) < 0.05


def test_a_fixture_without_poses_yet_waits_and_a_single_pose_is_taken(tmp_path):
    sim = simulate(SimulationSpec(n_poses=100, seed=8, fixtures=((0.45, 0.1, 0.15), (0.45, -0.1, 0.15))))
    live = LiveEstimator(Experiment.from_mapping(sim.experiment()))
    first = np.flatnonzero(sim.fixture_id == 0)[:40]
    live.add(sim.q_measured[first], sim.fixture_id[first])
    assert live.update() is None  # fixture 1 has no pose: the dataset is not complete yet
    on_1 = np.flatnonzero(sim.fixture_id == 1)
    live.add(sim.q_measured[on_1[0]], 1)  # one pose, (n,)
    # one distance for fixture 1's three coordinates: no estimate (not a 10^11 m std), and it starts again
    assert live.update() is None and "do not determine" in live.last_error
    for k in on_1[1:3]:
        live.add(sim.q_measured[k], 1)
    estimate = live.update()
    assert estimate.n_poses == 43 and estimate.per_fixture == {0: 40, 1: 3}
    assert np.all(estimate.stddev < 0.01) and estimate.residual_rms < 1e-3


def test_a_resumed_recording_gives_the_live_estimate_the_poses_stored_before(tmp_path):
    sim = simulate(SimulationSpec(n_poses=80, seed=9))
    source = sim.write(tmp_path / "sim")
    lines = (source / "poses.csv").read_text().splitlines()
    store = PoseStore.open(tmp_path / "rec", source / "experiment.toml")
    store.start(lines[0])
    for line in lines[1:41]:
        store.append(line)
    again = PoseStore.open(tmp_path / "rec", source / "experiment.toml")
    live = live_estimator(again)
    server = RecordServer(again, ("127.0.0.1", 0), log=io.StringIO(), live=live)
    try:
        assert live.n_added == 40
        assert live.update().n_poses == 40
        assert np.array_equal(np.concatenate([p.dataset.q_measured for p in live.parts]), sim.q_measured[:40])
    finally:
        server.listener.close()


def test_an_update_evaluates_the_new_poses_and_every_pose_only_now_and_then(monkeypatch):
    """The poses whose kinematics an update evaluates, and the rows it checks, do not grow with the poses
    stored (amortised: every pose is relinearised only when the estimate has moved or the recording has
    grown by a fraction), where relinearising every pose at every update would make the later updates
    evaluate several times more than the early ones."""
    import graphcal.estimation.chain as chain

    evaluated = []

    def counting(real):
        def spy(model, q, *args, **kwargs):
            evaluated.append(len(q))
            return real(model, q, *args, **kwargs)
        return spy

    for name in ("jacobians", "second_order_jacobians"):
        monkeypatch.setattr(chain, name, counting(getattr(chain, name)))
    checked = []
    real_check = Dataset.from_experiment.__func__

    def check_spy(cls, experiment, q, *args, **kwargs):
        checked.append(len(q))
        return real_check(cls, experiment, q, *args, **kwargs)

    monkeypatch.setattr(Dataset, "from_experiment", classmethod(check_spy))
    sim = simulate(SimulationSpec(n_poses=1240, seed=11))
    live = LiveEstimator(Experiment.from_mapping(sim.experiment()))
    live.add(sim.q_measured[:40], sim.fixture_id[:40])
    assert live.update() is not None  # Levenberg-Marquardt from nominal on the first 40
    per_update, per_check = [], []
    for start in range(40, 1240, 20):
        live.add(sim.q_measured[start:start + 20], sim.fixture_id[start:start + 20])
        evaluated.clear()
        checked.clear()
        assert live.update().n_poses == start + 20
        per_update.append(sum(evaluated))
        per_check.append(sum(checked))
    assert len(per_update) == 60 and min(per_update) >= 20  # each update evaluates its new poses at least
    early, late = sum(per_update[5:25]), sum(per_update[40:60])  # 140-540 poses stored against 840-1240
    # relinearising every pose at every update: 16,100 and 45,440 (89,020 in all); here 3,580 and 4,620 (14,640)
    assert late <= 2 * early and late <= 15 * 400, (early, late)
    assert sum(per_update) <= 20 * 1240, sum(per_update)
    # the rows checked: the new ones, and every one only when every pose is relinearised (the same counts)
    early, late = sum(per_check[5:25]), sum(per_check[40:60])
    assert late <= 2 * early and late <= 15 * 400, (early, late)


def test_the_new_rows_alone_are_corrected_as_the_whole_recording_would_be():
    """Only the new rows are checked at an update, yet a pose at rest right after an update takes the sign
    of the motion before it (the stiction of ``[friction]``), as in the dataset of every pose."""
    sim = simulate(SimulationSpec(n_poses=120, seed=5, gravity=True, friction=True))
    v = sim.velocities.copy()
    v[50:53] = 0.0  # at rest: the first poses of the second update, the motion before them in the first
    v[80:90:2] = 0.0
    whole = Dataset.from_arrays(sim.experiment(), sim.q_measured, sim.fixture_id, sim.torques, v)
    assert np.any(whole.approach[50:53] != 0)
    live = LiveEstimator(Experiment.from_mapping(sim.experiment()))
    for start in range(0, 120, 50):
        part = slice(start, start + 50)
        live.add(sim.q_measured[part], sim.fixture_id[part], sim.torques[part], v[part])
        rows, signs = live._new_rows()
        assert np.array_equal(rows.approach, whole.approach[part]) and np.array_equal(rows.q, whole.q[part])
        assert np.array_equal(signs, whole.approach[part])
        assert live.update().n_poses == min(120, start + 50)


def test_the_live_stds_are_gtsam_marginals_of_the_batch_graph_at_the_live_estimate():
    """The live covariance (from the QR of the folded rows and the priors, GTSAM's) against
    ``gtsam.Marginals`` of the batch graph of the same poses, linearised at the live estimate: equal at the
    first update (every row evaluated where the batch graph is), within 0.1 % after the estimate has moved
    (the folded rows are each chunk's at the estimate it was evaluated at)."""
    import gtsam

    from graphcal.estimation.graph import STATE_KEY, build_problem, values_from_vector

    sim = simulate(SimulationSpec(n_poses=200, seed=7, fixtures=((0.45, 0.1, 0.15), (0.45, -0.1, 0.15))))
    order = np.random.default_rng(0).permutation(200)
    q, fid = sim.q_measured[order], sim.fixture_id[order]
    live = LiveEstimator(Experiment.from_mapping(sim.experiment()))
    gaps = []
    for stop in (40, 100, 140, 160, 170, 180, 200):
        live.add(q[live.n_added:stop], fid[live.n_added:stop])
        passes = live.refreshes
        estimate = live.update()
        batch = build_problem(Dataset.from_arrays(sim.experiment(), q[:stop], fid[:stop]), live.options)
        assert batch.layout.estimated_names == estimate.names
        cov = gtsam.Marginals(batch.graph, values_from_vector(batch, estimate.estimates)).marginalCovariance(STATE_KEY)
        gaps.append((live.refreshes > passes, float(np.max(np.abs(np.sqrt(np.diag(cov)) / estimate.stddev - 1)))))
    assert gaps[0][1] < 1e-9, gaps
    assert all(gap < 1e-3 for _, gap in gaps), gaps
    assert any(r for r, _ in gaps[1:]) and not all(r for r, _ in gaps[1:]), gaps  # both kinds of update


def test_gtsams_message_is_shown_by_its_first_line_with_words():
    import gtsam
    import pytest

    from graphcal.errors import first_line

    linear = gtsam.GaussianFactorGraph()  # one variable seen only along (1, 1): indeterminate
    linear.add(gtsam.JacobianFactor(1, np.ones((2, 2)), np.zeros(2), gtsam.noiseModel.Unit.Create(2)))
    with pytest.raises(RuntimeError) as caught:
        linear.eliminateSequential()
    text = str(caught.value)
    assert text.splitlines()[0] == ""  # GTSAM's message starts with a newline
    assert first_line(text).startswith("Indeterminate linear system detected")
    assert first_line(" \n\n  second  \nthird") == "second" and first_line("") == first_line("\n \n") == ""
