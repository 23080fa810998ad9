"""Programs planned in seconds: the IK's reuse of solved prefixes and the closed-form IK give the same programs.

The programs must not change for being planned faster: a fixed set-up's
program is compared with the one the target-by-target tracker gave before
it reused prefixes (its counts and joint sums, to 1e-9 rad), and every trial
pass solved from a shared prefix with the same pass solved afresh.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from graphcal.program.chains import reused_prefixes, track_chain
from graphcal.program.options import ProgramOptions, SpiralOptions
from graphcal.program.passes import plan_program
from graphcal.program.spirals import plan_targets
from graphcal.progress import progress
from graphcal.robot.files import load_robot

#: The six default spiral directions, written out so that a change of the defaults does not move this set-up.
DIRECTIONS = ((0.0, 0.0, 1.0), (0.819, 0.0, 0.574), (0.0, 0.819, 0.574), (-0.483, -0.129, 0.866),
              (-0.25, -0.433, 0.866), (0.0, -0.819, 0.574))
FIXTURE = (0.45, 0.10, 0.15)
ROD = 0.25


def _options(**changes) -> ProgramOptions:
    settings = {"directions": DIRECTIONS, "spiral": SpiralOptions(spacing=0.01), "wrist": "both", "split": True}
    return ProgramOptions(**{**settings, **changes})


def test_fixed_setup_program_is_the_one_planned_before():
    """The IRB 140 at (0.45, 0.10, 0.15) m, rod 0.25 m, six spirals 10 mm apart, both wrists, split passes: the
    program the tracker planned before it reused solved prefixes (counts and joint sums measured then)."""
    program = plan_program(load_robot("irb140"), FIXTURE, ROD, _options(), robot="irb140")
    assert (program.n_targets, program.n_planned, len(program.unreachable), program.n_passes,
            program.n_recorded) == (1414, 1414, 0, 6, 1152)
    assert program.joints.sum() == pytest.approx(2868.4550998297677, abs=1e-9)
    assert np.abs(program.joints).sum() == pytest.approx(9272.105523987782, abs=1e-9)
    assert "3 passes, spirals 0-2, 3, 4-5" in program.pass_note


def _fresh(model, path, options, lower, upper):
    with progress("test", total=path.n_targets) as bar:
        return track_chain(model, path, options, lower, upper, bar)


def test_trial_passes_from_a_shared_prefix_equal_the_passes_solved_afresh():
    """Guides of the trial passes directions[0:k] share the dock, transport and first spirals: inside
    reused_prefixes each is solved from the longest prefix solved before, exactly as if solved alone, and only
    the targets after the shared prefix are solved."""
    model = load_robot("irb140")
    options = _options()
    lower = np.asarray(model.lower) + options.limit_margin
    upper = np.asarray(model.upper) - options.limit_margin
    guides = [plan_targets(FIXTURE, ROD, _options(directions=DIRECTIONS[:k], spiral=SpiralOptions(spacing=0.02)))
              for k in (4, 3, 2)]
    with reused_prefixes() as counts:
        shared = [_fresh(model, g, options, lower, upper) for g in guides]
    alone = [_fresh(model, g, options, lower, upper) for g in guides]
    for a, b in zip(shared, alone, strict=True):
        assert np.array_equal(a.target, b.target) and np.array_equal(a.joints, b.joints)
        assert a.unreachable == b.unreachable and a.sign == b.sign
    total = sum(g.n_targets for g in guides)
    assert counts.solved + counts.reused == total
    # the 3- and 2-spiral passes solve only their way back to the dock
    back = sum(int(np.sum(np.arange(g.n_targets) > np.flatnonzero(g.spiral == len(DIRECTIONS[:k]) - 1)[-1]))
               for g, k in zip(guides[1:], (3, 2), strict=True))
    assert counts.solved == guides[0].n_targets + back, (counts, total)


def test_a_prefix_is_not_reused_across_options_or_fixtures():
    """A chain solved with other IK options or at another fixture is not a prefix of this one."""
    model = load_robot("irb140")
    options = _options()
    lower = np.asarray(model.lower) + options.limit_margin
    upper = np.asarray(model.upper) - options.limit_margin
    guide = plan_targets(FIXTURE, ROD, _options(directions=DIRECTIONS[:1], spiral=SpiralOptions(spacing=0.02)))
    moved = plan_targets((0.45, 0.10, 0.16), ROD, _options(directions=DIRECTIONS[:1],
                                                             spiral=SpiralOptions(spacing=0.02)))
    with reused_prefixes() as counts:
        _fresh(model, guide, options, lower, upper)
        _fresh(model, guide, _options(centring=1.0), lower, upper)
        _fresh(model, moved, options, lower, upper)
        assert counts.reused == 0
        again = _fresh(model, guide, options, lower, upper)
        assert counts.reused == guide.n_targets
        _fresh(pickle.loads(pickle.dumps(model)), guide, options, lower, upper)  # the robot as a worker gets it
        assert counts.reused == 2 * guide.n_targets
    assert np.array_equal(again.joints, _fresh(model, guide, options, lower, upper).joints)


def test_the_set_up_search_gives_the_same_result_with_two_worker_processes():
    """Candidates, then the chosen, refined and scattered programs, planned by two forked workers: the same
    candidates table, programs and prediction as in one process."""
    from math import radians

    from graphcal.program.options import cap_directions
    from graphcal.studies.setup_search import search_setup

    box = ((0.25, -0.35, 0.2), (0.3, -0.35, 0.2))
    runs = [search_setup("irb140", box, ROD, 60, steps=2, turns=(0.0,), refine=1,
                         refine_directions=cap_directions(3, radians(80.0)), scatter_draws=5_000, jobs=jobs)
            for jobs in (1, 2)]
    one, two = runs
    assert list(one.candidates["pattern"]) == ["6 spirals"] * 2 + ["6 spirals, chosen", "3 cap spirals, chosen",
                                                                   "scattered poses, chosen"]
    assert one.candidates.equals(two.candidates)
    assert one.kept == two.kept and len(one.programs) == len(two.programs)
    for a, b in zip(one.programs, two.programs, strict=True):
        assert np.array_equal(a.joints, b.joints) and a.kinds == b.kinds
    assert one.prediction.std == two.prediction.std


def test_the_set_up_search_refuses_no_workers():
    from graphcal.errors import GraphcalError
    from graphcal.studies.setup_search import search_setup

    with pytest.raises(GraphcalError, match="jobs must be 1 or more"):
        search_setup("irb140", ((0.25, -0.35, 0.2), (0.25, -0.35, 0.2)), ROD, 60, jobs=0)


def test_chains_solved_together_equal_chains_solved_one_by_one():
    """Guides at several fixtures and spiral sets advanced together (one vectorised IK call per round and kind
    of attempt): every chain is the one track_chain solves on its own, targets, joints and reasons."""
    from graphcal.program.chains import solve_chains_together

    model = load_robot("irb140")
    options = _options()
    lower = np.asarray(model.lower) + options.limit_margin
    upper = np.asarray(model.upper) - options.limit_margin
    guides = [plan_targets(fixture, ROD, _options(directions=DIRECTIONS[a:b], spiral=SpiralOptions(spacing=0.02)))
              for fixture, (a, b) in (((0.45, 0.10, 0.15), (0, 6)), ((0.25, -0.35, 0.10), (0, 3)),
                                      ((0.5, 0.35, 0.3), (2, 6)), ((0.375, 0.0, 0.2), (5, 6)))]
    with reused_prefixes() as counts:
        solve_chains_together(model, guides, options, lower, upper)
        assert counts.solved == sum(g.n_targets for g in guides)
        together = [_fresh(model, g, options, lower, upper) for g in guides]
        assert counts.reused == sum(g.n_targets for g in guides)
    for guide, a in zip(guides, together, strict=True):
        b = _fresh(model, guide, options, lower, upper)
        assert np.array_equal(a.target, b.target) and np.array_equal(a.joints, b.joints)
        assert a.unreachable == b.unreachable and a.sign == b.sign
    assert any(t.unreachable for t in together)  # the attempts that fail are compared too


def test_rotation_vectors_are_scipys():
    """The pose IK's orientation error: the rotation vector of a matrix, as scipy's ``as_rotvec`` gives it, to
    1e-15 rad, over random rotations and the hard cases (the identity, angles of 1e-9 rad and about pi)."""
    from scipy.spatial.transform import Rotation

    from graphcal.robot.ik import rotation_vectors

    rng = np.random.default_rng(3)
    axes = rng.normal(size=(600, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    angles = np.concatenate([rng.uniform(0, np.pi, 300), [0.0] * 50, [1e-9] * 50, [1e-3] * 50, [0.99e-3] * 50,
                             [np.pi - 1e-7] * 50, [np.pi * 0.999] * 50])
    vectors = axes * angles[:, None]
    matrices = Rotation.from_rotvec(vectors).as_matrix()
    ours, theirs = rotation_vectors(matrices), Rotation.from_matrix(matrices).as_rotvec()
    assert np.allclose(ours, theirs, rtol=0, atol=2e-15)
    assert np.allclose(ours, vectors, rtol=0, atol=1e-8)


def test_the_dock_moves_import_no_scipy():
    """The IK of the moves into and out of the dock (the pose IK) needs no scipy: a ``graphcal program`` run
    does not pay its import (about a quarter of a second)."""
    import subprocess
    import sys

    probe = ("import sys, numpy as np\nfrom graphcal.robot.files import load_robot\n"
             "from graphcal.robot.ik import pose_ik\nfrom graphcal.robot.kinematics import forward\n"
             "m = load_robot('irb140')\nq = np.full((1, 6), 0.3)\nf = forward(m, q)\n"
             "q2, ok = pose_ik(m, f[:, :3, 3], f[:, :3, :3], q + 0.05)\n"
             "print(bool(ok[0]), 'scipy.spatial' in sys.modules)")
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert run.stdout.split() == ["True", "False"], run.stderr[-2000:]


def test_the_projection_gives_up_only_rows_that_end_outside_the_bounds():
    """The pool's projection onto the sphere gives up the rows far outside the joint limits (less the margin) for
    their step: every row that ends on the sphere inside the bounds is the same, to the bit, as without."""
    from graphcal.robot.ik import project_to_sphere

    for name, fixture, rod in (("irb140", (0.45, 0.10, 0.15), 0.25), ("panda", (0.476, 0.0, 0.154), 0.257)):
        model = load_robot(name)
        lower, upper = np.asarray(model.lower), np.asarray(model.upper)
        draws = lower + (upper - lower) * np.random.default_rng(8).random((6000, model.n_joints))
        bounds = (lower + 0.02, upper - 0.02)
        plain, on = project_to_sphere(model, draws, np.asarray(fixture), rod)
        pruned, on_pruned = project_to_sphere(model, draws, np.asarray(fixture), rod, within=bounds)
        inside = on & model.within_limits(plain, tol=-0.02)
        assert inside.sum() > 500 and (on & ~on_pruned).sum() > 1000  # rows given up, and rows kept
        assert np.array_equal(on_pruned & model.within_limits(pruned, tol=-0.02), inside)
        assert np.array_equal(pruned[inside], plain[inside])
