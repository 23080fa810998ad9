"""The collision check: coal's distances against a closed form, the cell file, check-program, graphcal program."""

import math
import re
from dataclasses import replace

import numpy as np
import pytest

from graphcal.cell.bodies import Capsule, robot_capsules
from graphcal.cell.check import _cell_shapes, _distances, _Shapes, check_motion, sample_motion
from graphcal.cell.description import DEFAULT_CELL, Box, Cell, CellError, load_cell
from graphcal.cli import main
from graphcal.robot.files import builtin_robots, load_robot, robot_from_toml_text
from graphcal.robot.kinematics import forward, link_frames
from tests.helpers import one_line_error

#: IRB 140 joints (deg): the wrist bent down and the arm reaching forward, low: link 5 dips below the floor
FLOOR_HIT = (0, 85, 0, 0, -90, 0)
#: a target clear of everything and its wrist flip (the same flange pose): one fixture fits both
CLEAR, FLIPPED = (0, 30, -20, 0, 80, 0), (0, 30, -20, 180, -80, 180)


def segment_distance(p1, q1, p2, q2) -> float:
    """The distance between segments p1-q1 and p2-q2 (closest points by clamped parameters, Ericson 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = d1 @ d1, d2 @ d2, d2 @ r
    if a <= 1e-300 and e <= 1e-300:
        return float(np.linalg.norm(r))
    if a <= 1e-300:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = d1 @ r
        if e <= 1e-300:
            s, t = min(max(-c / a, 0.0), 1.0), 0.0
        else:
            b = d1 @ d2
            denom = a * e - b * b
            s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > 1e-300 else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                s, t = min(max(-c / a, 0.0), 1.0), 0.0
            elif t > 1.0:
                s, t = min(max((b - c) / a, 0.0), 1.0), 1.0
    return float(np.linalg.norm((p1 + s * d1) - (p2 + t * d2)))


def test_coal_capsule_distances_match_the_closed_form():
    rng = np.random.default_rng(7)
    n = 300
    a1, b1 = rng.uniform(-0.5, 0.5, (n, 3)), rng.uniform(-0.5, 0.5, (n, 3))
    a2, b2 = rng.uniform(-0.5, 0.5, (n, 3)), rng.uniform(-0.5, 0.5, (n, 3))
    b2[:50] = a2[:50] + (b1[:50] - a1[:50]) * 0.7  # parallel pairs
    b2[50:80] = a2[50:80]  # a sphere against a capsule
    r1, r2 = 0.01, 0.02
    shapes = _Shapes([Capsule(0, r1, a1, b1), Capsule(1, r2, a2, b2)])
    got = _distances(shapes, [(0, 1)], [], [], n)[:, 0]
    want = np.array([segment_distance(a1[k], b1[k], a2[k], b2[k]) for k in range(n)]) - r1 - r2
    separated = want > 0
    assert separated.sum() > 250
    assert np.abs(got[separated] - want[separated]).max() < 1e-9
    assert (got[~separated] < 1e-9).all()  # overlapping capsules: a negative (signed) distance


def test_every_builtin_robot_has_link_radii():
    for name in builtin_robots():
        model = load_robot(name)
        assert model.link_radius is not None and len(model.link_radius) == model.n_joints, name
        assert all(0.01 < r < 0.5 for r in model.link_radius), name
        assert "Link radii" in model.source, name


def test_robot_file_link_radius_checked():
    joint = "[[joint]]\na = 0.3\nd = 0.2\nlimits_deg = [-90, 90]\n"
    with pytest.raises(Exception, match="'link_radius' -0.05 m must be zero or positive"):
        robot_from_toml_text(joint + "link_radius = -0.05\n", "bad.toml")
    with pytest.raises(Exception, match="'link_radius' is given for 1 of 2 joints"):
        robot_from_toml_text(joint + "link_radius = 0.05\n" + joint, "bad.toml")


def test_sampling_is_at_most_one_degree_of_any_joint():
    q = np.radians([[0, 0, 0, 0, 0, 0], [0, 0, 0, 170, 0, 0], [10, 0, 0, 170, 0, 0.5]])
    samples, where, fraction = sample_motion(q)
    assert np.abs(np.diff(samples, axis=0)).max() <= math.radians(1.0) + 1e-12
    assert np.allclose(samples[where == 0][0], q[0]) and np.allclose(samples[-1], q[-1])
    assert len(samples) == 170 + 10 + 1 and (fraction[where == 2] == 0).all()


def test_link_capsules_follow_the_chain():
    model = load_robot("irb140")
    capsules = robot_capsules(model, np.zeros((1, 6)), DEFAULT_CELL)
    column = next(c for c in capsules if c.body == 1)
    assert np.allclose(column.a[0], 0) and np.allclose(column.b[0], [0, 0, 0.352])  # d1 along the base axis
    forearm = next(c for c in capsules if c.body == 4)
    assert np.isclose(np.linalg.norm(forearm.b[0] - forearm.a[0]), 0.380) and forearm.radius == 0.04
    ball = next(c for c in capsules if c.body == 8)
    assert np.allclose(ball.a[0], forward(model, np.zeros(6))[:3, 3])


def _program(tmp_path, targets, fixture, name="p.csv"):
    """A hand-written program CSV for the IRB 140: joints in deg, kinds dock ... dock."""
    lines = ["# robot = irb140", f"# fixture = {', '.join(map(str, fixture))}", "# rod_length = 0.25",
             "q1,q2,q3,q4,q5,q6,kind,spiral,target"]
    for k, q in enumerate(targets):
        kind = "dock" if k in (0, len(targets) - 1) else "spiral"
        lines.append(",".join([*(repr(math.radians(v)) for v in q), kind, "0" if kind == "spiral" else "-1", str(k)]))
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def _fixture(q):
    """The fixture 0.25 m out along the tool axis of the IRB 140 at joints q (deg)."""
    frame = forward(load_robot("irb140"), np.radians(q))
    return tuple(float(v) for v in frame[:3, 3] + 0.25 * frame[:3, 2])


def test_colliding_program_refused_naming_the_target(tmp_path, capsys):
    path = _program(tmp_path, [CLEAR, FLOOR_HIT, FLOOR_HIT], _fixture(FLOOR_HIT))
    assert main(["check-program", str(path)]) == 1
    out = capsys.readouterr().out
    assert "target 1 (spiral 0): link 5 vs floor, 40.2 mm into each other" in out, out
    assert "COLLISIONS: 2 target(s)" in out


def test_clean_program_passes(tmp_path, capsys):
    path = _program(tmp_path, [CLEAR, CLEAR], _fixture(CLEAR))
    assert main(["check-program", str(path)]) == 0
    out = capsys.readouterr().out
    assert "collisions: none" in out and "pass 0: smallest clearance 7.5 mm (link 5 vs ball" in out, out


def test_the_move_between_clear_targets_is_checked(tmp_path, capsys):
    """The wrist flip swings the flange through a box that neither end touches."""
    path = _program(tmp_path, [CLEAR, FLIPPED], _fixture(CLEAR))
    cell = tmp_path / "cell.toml"
    cell.write_text('[[box]]\nname = "post"\nmin = [0.68, -0.02, 0.60]\nmax = [0.72, 0.02, 0.64]\n')
    assert main(["check-program", str(path), "--cell", str(cell)]) == 1
    out = capsys.readouterr().out
    assert "COLLISIONS: 0 target(s), 1 move(s)" in out, out
    assert "move target 0 (dock) -> next target" in out and "box 'post'" in out, out


def test_the_default_cell_is_the_floor_and_the_stand(tmp_path):
    cell = tmp_path / "cell.toml"
    cell.write_text("floor = -0.1\n[stand]\nradius = 0.0\n")
    assert load_cell(cell) == Cell(floor=-0.1, stand_radius=0.0)
    assert load_cell(None) == DEFAULT_CELL
    model, q = load_robot("irb140"), np.radians([FLOOR_HIT])
    low = check_motion(model, q, _fixture(FLOOR_HIT), 0.25, load_cell(cell))
    assert low.clean  # the floor 0.1 m lower: link 5 clears it


@pytest.mark.parametrize("text, needles", [
    ("[rod]\nradius = -0.01\n", ("[rod] radius -0.01 m is negative",)),
    ("[[box]]\nmin = [300, -200, 0]\nmax = [900, 200, 400]\n", ("box 'box 1' min[0] 300 m", "in mm it would be 0.3 m")),
    ("[stand]\nradious = 0.02\n", ("unknown key 'radious' in [stand]; did you mean 'radius'?",)),
    ("[[cylinders]]\nradius = 0.1\n", ("unknown key 'cylinders'", "did you mean 'cylinder'?")),
    ("[[box]]\nname = 'table'\nmin = [0.2, -0.1, 0.0]\nmax = [0.1, 0.1, 0.1]\n",
     ("min x 0.2 m is not below max x 0.1 m",)),
    ("floor = 'ground'\n", ("'floor' must be a number (m)",)),
    ("[[box]]\nname = 'cabinet'\nmin = [0.3, 0.0, 0.0]\nmax = [0.6, 0.3, 0.5]\n", ("inside box 'cabinet'",)),
    ("[[cylinder]]\nname = 'pillar'\ncentre = [0.45, 0.1]\nradius = 0.05\nz = [0, 1]\n",
     ("inside cylinder 'pillar'",)),
    ("floor = 0.2\n", ("is not above the floor (z 0.2 m)",)),
])
def test_bad_cell_one_line(tmp_path, capsys, text, needles):
    cell = tmp_path / "cell.toml"
    cell.write_text(text)
    path = _program(tmp_path, [CLEAR, CLEAR], (0.45, 0.1, 0.15))
    one_line_error(capsys, ["check-program", path, "--cell", cell], str(cell), *needles)
    # graphcal program reads the cell and checks the fixture before it plans, and writes nothing
    out = tmp_path / "out.csv"
    one_line_error(capsys, ["program", "--fixture", "0.45,0.1,0.15", "--rod-length", "0.25", "--cell", cell,
                            "--csv", out], *needles)
    assert not out.exists()


def test_cell_errors_name_the_file():
    with pytest.raises(CellError, match="nowhere.toml: cell file not found"):
        load_cell("nowhere.toml")
    assert Box("b", (0, 0, 0), (1, 1, 1)).name == "b"


URDF = """<robot name="boxarm">
  <link name="base_link"><collision><geometry><cylinder radius="0.1" length="0.2"/></geometry>
    <origin xyz="0 0 0.1"/></collision></link>
  <link name="link1"><collision><origin xyz="0.25 0 0"/><geometry><box size="0.5 0.08 0.06"/></geometry></collision>
  </link>
  <link name="link2"><collision><geometry><mesh filename="package://nowhere/link2.stl"/></geometry></collision></link>
  <link name="ball_link"/>
  <joint name="j1" type="revolute"><parent link="base_link"/><child link="link1"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="0.5 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="tip" type="fixed"><parent link="link2"/><child link="ball_link"/><origin xyz="0.3 0 0"/></joint>
</robot>
"""


def test_urdf_collision_geometry_where_present(tmp_path):
    path = tmp_path / "boxarm.urdf"
    path.write_text(URDF)
    model = load_robot(path, tip="ball_link")
    tilt = np.array([[0.0, 0.0], [math.radians(45), -math.radians(90)]])  # link 1 level, then 45 deg down
    capsules = robot_capsules(model, tilt, DEFAULT_CELL)
    shapes = {c.body: type(c.shape).__name__ for c in capsules if c.shape is not None}
    assert shapes == {0: "Cylinder", 1: "Box"}  # link 2's mesh cannot be read: it keeps its capsule
    assert any(c.body == 2 and c.shape is None for c in capsules)
    box = next(c for c in capsules if c.body == 1)
    floor = _cell_shapes(Cell(stand_radius=0.0), np.zeros(3))
    height = _distances(_Shapes([box]), [], floor, [(0, 0)], 2)[:, 0]
    # link 1's box (0.06 m high, its axis at z 0.3) level, then pitched 45 deg about y: its far lower corner
    lowest = 0.3 - 0.5 * math.sin(math.pi / 4) - 0.03 * math.cos(math.pi / 4)
    assert abs(height[0] - 0.27) < 1e-9 and abs(height[1] - lowest) < 1e-9
    check = check_motion(model, tilt, (0.2, 0.6, 0.2), 0.5, Cell(stand_radius=0.0))
    assert "the URDF's collision geometry for base, link 1" in check.report()
    joint2 = check.collisions[-1]  # link 2 (its joint sphere) goes deepest
    assert (joint2.where, joint2.first, joint2.second) == (1, "link 2", "floor")


def test_a_target_whose_moves_collide_is_left_out(tmp_path):
    """Dock, the wrist flipped (the same ball, so on the sphere), dock: both moves swing through a post."""
    from graphcal.program.collision import avoid_collisions
    from graphcal.program.program import load_program

    program = load_program(_program(tmp_path, [CLEAR, FLIPPED, CLEAR], _fixture(CLEAR)))
    cell = Cell(boxes=(Box("post", (0.68, -0.02, 0.60), (0.72, 0.02, 0.64)),))
    kept, check = avoid_collisions(program, cell)
    assert check.clean and kept.n_targets == 2 and kept.kinds == ("dock", "dock")
    assert "re-planned: 1 target(s) left out (listed with the targets left out); before, 2 " in check.report()
    (lost,) = kept.unreachable
    assert str(lost).startswith("target 1 (spiral 0): collides on the move to it: link ") and "box 'post'" in str(lost)
    assert lost.cause == "a collision (graphcal.program.collision)"


def test_program_refused_when_it_collides(tmp_path, capsys):
    """A box about the robot's base column: every target collides, the docks too; nothing is written."""
    cell = tmp_path / "cell.toml"
    cell.write_text('[[box]]\nname = "cage"\nmin = [-0.2, -0.2, 0.1]\nmax = [0.2, 0.2, 0.2]\n')
    out = tmp_path / "p.csv"
    one_line_error(capsys, ["program", "--fixture", "0.45,0.1,0.15", "--rod-length", "0.25", "--wrist", "one",
                            "--record-all", "--spacing", "0.1", "--cell", cell, "--csv", out],
                   "the program collides at", "leaving them out cannot make it clear", "nothing written")
    assert not out.exists()


def test_a_target_in_collision_is_turned_about_its_ball_until_clear():
    """One spiral over the top: a box 4 mm into the wrist at the spiral's outermost target (58)."""
    from graphcal.program.collision import avoid_collisions, check_program
    from graphcal.program.options import ProgramOptions, SpiralOptions
    from graphcal.program.passes import make_program

    options = ProgramOptions(directions=((0, 0, 1),), wrist="one", spiral=SpiralOptions(spacing=0.05))
    program = make_program("irb140", (0.45, 0.1, 0.15), 0.25, options)
    cell = Cell(boxes=(Box("lamp", (0.5839, 0.0698, 0.421), (0.6139, 0.1298, 0.481)),))
    before = check_program(program, cell)
    assert not before.clean and before.clearance < -3.9e-3 and "target 58 (spiral 0): link 5 vs box 'lamp'" in \
        before.report()
    replanned, check = avoid_collisions(program, cell, options=options)
    assert check.clean and check.clearance > 1e-3
    assert "target(s) turned about the ball; before, 3 target(s) and move(s) collided, at worst link 5 vs box " \
        "'lamp' 4.0 mm into each other" in check.report()
    assert replanned.n_targets == program.n_targets and not replanned.unreachable  # every target kept
    assert np.abs(replanned.sphere_error()).max() < 1e-9  # still on the sphere
    assert replanned.tool_tilt().max() <= options.tilt_limit
    turned = np.flatnonzero(np.abs(replanned.joints - program.joints).max(axis=1) > 0)
    assert 58 in turned and len(turned) < 30


@pytest.mark.parametrize("robot", ["irb140", "ur5e"])
def test_the_broad_phase_finds_the_same_closest_pairs(robot):
    from graphcal.cell.check import clearances

    model = load_robot(robot)
    q = np.random.default_rng(3).uniform(model.lower, model.upper, (300, model.n_joints))
    cell = Cell(boxes=(Box("table", (0.3, -0.6, 0.0), (0.9, -0.3, 0.4)),))
    fast = clearances(model, q, (0.45, 0.1, 0.15), cell)
    full = clearances(model, q, (0.45, 0.1, 0.15), cell, broad_phase=False)
    assert np.array_equal(fast[0], full[0]) and np.array_equal(fast[1], full[1])
    assert (fast[0] < 0).sum() > 30  # random configurations collide often: the comparison sees both sides


def test_the_broad_phase_bound_of_two_capsules_is_their_segments_distance():
    from graphcal.cell.segments import segment_distances

    rng = np.random.default_rng(11)
    n = 400
    p1, q1, p2, q2 = (rng.uniform(-0.5, 0.5, (n, 3)) for _ in range(4))
    q2[:60] = p2[:60] + (q1[:60] - p1[:60]) * -1.3  # parallel (and anti-parallel) segments
    q1[60:90] = p1[60:90]  # a point against a segment
    q2[90:110], q1[100:110] = p2[90:110], p1[100:110]  # a segment against a point, two points
    got = segment_distances(p1, q1, p2, q2)
    want = np.array([segment_distance(p1[k], q1[k], p2[k], q2[k]) for k in range(n)])
    assert np.abs(got - want).max() < 1e-12


def test_segment_distances_stacked_are_the_distances_of_each_part():
    """The broad phase bounds every capsule against every obstacle's bounding sphere in one call of stacked rows:
    the same distances, bit for bit, as one call per capsule."""
    from graphcal.cell.segments import segment_distances

    rng = np.random.default_rng(12)
    parts = [tuple(rng.uniform(-0.5, 0.5, (m, 3)) for _ in range(2)) for m in (1, 7, 300, 33)]
    centre = rng.uniform(-0.5, 0.5, 3)
    alone = [segment_distances(a, b, np.broadcast_to(centre, a.shape), np.broadcast_to(centre, a.shape))
             for a, b in parts]
    rows = sum(len(a) for a, _ in parts)
    together = segment_distances(np.concatenate([a for a, _ in parts]), np.concatenate([b for _, b in parts]),
                                 np.broadcast_to(centre, (rows, 3)), np.broadcast_to(centre, (rows, 3)))
    assert np.array_equal(together, np.concatenate(alone))


@pytest.mark.parametrize("robot", ["irb140", "ur5e"])
def test_the_clearance_screen_finds_every_pair_within_it(robot):
    from graphcal.cell.check import clearances

    model = load_robot(robot)
    q = np.random.default_rng(5).uniform(model.lower, model.upper, (300, model.n_joints))
    cell = Cell(boxes=(Box("table", (0.3, -0.6, 0.0), (0.9, -0.3, 0.4)),))
    full, which, _ = clearances(model, q, (0.45, 0.1, 0.15), cell, broad_phase=False)
    within = float(np.median(full))  # random configurations collide often: half of them deeper than this
    screened, which_screened, _ = clearances(model, q, (0.45, 0.1, 0.15), cell, within=within)
    close = full <= within
    assert 0 < close.sum() < len(q)  # both sides seen
    assert np.array_equal(screened[close], full[close]) and np.array_equal(which_screened[close], which[close])
    assert (screened[~close] > within).all()


def test_the_check_computes_exactly_what_it_reports():
    """check_motion asks coal only for the samples that can collide or be their pass's closest: its collisions
    and each pass's closest contact are those of every distance computed."""
    from graphcal.cell.check import _summary, clearances

    model = load_robot("irb140")
    q = np.random.default_rng(8).uniform(model.lower, model.upper, (60, 6)) * 0.5
    passes = np.repeat([0, 1, 2], 20)
    fixture, cell = (0.45, 0.1, 0.15), load_cell(None)
    check = check_motion(model, q, fixture, 0.25, cell, passes=passes, step=math.radians(5))
    samples, where, fraction = sample_motion(q, math.radians(5))
    between = (fraction > 0) & (passes[np.minimum(where + 1, len(q) - 1)] != passes[where])
    best, which, names = clearances(model, samples, fixture, cell, between, broad_phase=False)
    full = _summary(best, which, names, where, fraction, passes, check.labels, cell.margin, check.step,
                    check.radii_note)
    assert check.collisions == full.collisions and check.closest == full.closest
    assert 5 < len(full.collisions) < len(samples)


def test_a_point_against_segments_is_the_segment_distance_bit_for_bit():
    from graphcal.cell.segments import point_distances, segment_distances

    rng = np.random.default_rng(13)
    a, b, c = (rng.uniform(-0.5, 0.5, (500, 3)) for _ in range(3))
    b[:40] = a[:40]  # a sphere's segment is a point
    c[40:60] = a[40:60]  # the point at a segment's end
    assert np.array_equal(point_distances(a, b, c), segment_distances(a, b, c, c))


@pytest.mark.parametrize("within", [None, 0.0, 0.02])
def test_the_screen_of_clear_poses_finds_what_every_distance_finds(within):
    """Poses clear of the cell, as a program's are: most pairs' bounding spheres are far apart, and the pairs
    they leave out change neither a sample's closest pair within the screen nor a group's closest sample."""
    from graphcal.cell.check import clearances

    model = load_robot("irb140")
    home = np.array([0.3, 0.2, 0.1, 0.5, 0.8, 0.0])
    q = home + np.random.default_rng(9).uniform(-0.6, 0.6, (400, 6))
    fixture, cell = (0.45, 0.1, 0.15), load_cell(None)
    groups = np.repeat([0, 1, 2, 3], 100)
    full, which, _ = clearances(model, q, fixture, cell, broad_phase=False)
    screened, which_screened, _ = clearances(model, q, fixture, cell, within=within,
                                             closest_of=None if within is None else groups)
    keep = np.ones(len(q), dtype=bool) if within is None else full <= within
    for g in range(4):  # each group's closest sample
        keep[np.flatnonzero(groups == g)[np.argmin(full[groups == g])]] = True
    assert np.array_equal(screened[keep], full[keep]) and np.array_equal(which_screened[keep], which[keep])
    assert (screened[~keep] > (within or 0.0)).all() and (full > 0).mean() > 0.5


def test_a_program_written_elsewhere_takes_its_set_up_from_the_flags(tmp_path, capsys):
    path = _program(tmp_path, [CLEAR, FLOOR_HIT, CLEAR], _fixture(FLOOR_HIT))
    bare = tmp_path / "bare.csv"
    bare.write_text("\n".join(line for line in path.read_text().splitlines() if not line.startswith("#")) + "\n")
    one_line_error(capsys, ["check-program", bare], "bare.csv: missing header line '# robot = ...' (or give robot)")
    fixture = ",".join(map(str, _fixture(FLOOR_HIT)))
    assert main(["check-program", str(bare), "--robot", "irb140", "--fixture", fixture, "--rod-length", "0.25"]) == 1
    assert "target 1 (spiral 0): link 5 vs floor" in capsys.readouterr().out


def test_the_check_in_chunks_reports_what_one_pass_over_every_sample_does():
    """check_motion screens about CHECK_CHUNK samples at a time, each chunk from a sample outside a dock stretch:
    the same collisions and closest contacts as every sample's distances screened at once (to 1e-12 m: a chunk
    whose rod keeps its length to 1e-12 m gives coal one rod shape, another one per sample)."""
    from graphcal.cell.check import CHECK_CHUNK, _clearances_in_chunks, _summary, clearances

    model = load_robot("irb140")
    q = np.random.default_rng(14).uniform(model.lower, model.upper, (70, 6)) * 0.6
    passes = np.repeat([0, 1], 35)
    fixture, cell, step = (0.45, 0.1, 0.15), load_cell(None), math.radians(0.5)
    samples, where, fraction = sample_motion(q, step)
    assert len(samples) > 2 * CHECK_CHUNK
    between = (fraction > 0) & (passes[np.minimum(where + 1, len(q) - 1)] != passes[where])
    between |= (where >= 20) & (where < 24)  # a stretch with the rod in its dock, inside the first chunk or across it
    got = _clearances_in_chunks(model, samples, np.asarray(fixture), cell, between, passes[where])
    want = clearances(model, samples, fixture, cell, between, within=cell.margin, closest_of=passes[where])
    assert got[2] == want[2]
    summaries = [_summary(best, which, names, where, fraction, passes, tuple(map(str, range(len(q)))), cell.margin,
                          step, "") for best, which, names in (got, want)]
    chunked, whole = summaries
    for mine, theirs in ((chunked.collisions, whole.collisions), (chunked.closest, whole.closest)):
        assert [replace(c, distance=0.0) for c in mine] == [replace(c, distance=0.0) for c in theirs]
        assert max(abs(a.distance - b.distance) for a, b in zip(mine, theirs, strict=True)) < 1e-12
    assert 5 < len(whole.collisions)
def _cylinder_stl(path, radius: float, length: float, segments: int) -> None:
    """A binary STL of a closed cylinder along x from 0 to ``length`` (m), its circles ``segments``-gons
    (inscribed: every vertex on the true cylinder; none on the link's -z side, where an edge's middle is)."""
    t = 2 * math.pi * (np.arange(segments) + 0.5) / segments
    ring = np.column_stack([np.zeros(segments), radius * np.cos(t), radius * np.sin(t)])
    near, far = ring, ring + (length, 0.0, 0.0)
    nxt = np.roll(np.arange(segments), -1)
    tris = []
    for i, j in zip(range(segments), nxt, strict=True):
        tris += [(near[i], far[i], far[j]), (near[i], far[j], near[j])]  # the side
        tris += [((0.0, 0.0, 0.0), near[j], near[i]), ((length, 0.0, 0.0), far[i], far[j])]  # the caps
    tris = np.asarray(tris, dtype=float)
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    record = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attribute", "<u2")])
    data = np.zeros(len(tris), dtype=record)
    data["normal"], data["vertices"] = normals, tris
    with open(path, "wb") as f:
        f.write(b"graphcal test cylinder".ljust(80, b" "))
        f.write(np.uint32(len(tris)).tobytes())
        f.write(data.tobytes())


def _mesh_arm(tmp_path, radius: float, length: float, segments: int):
    _cylinder_stl(tmp_path / "link2.stl", radius, length, segments)
    path = tmp_path / "mesharm.urdf"
    path.write_text(URDF.replace("package://nowhere/link2.stl", "link2.stl"))
    return path, load_robot(path, tip="ball_link")


def test_a_urdf_mesh_link_is_its_mesh_to_its_tessellation(tmp_path):
    """Link 2 of the box arm as a mesh file next to the URDF: a closed cylinder (radius 30 mm, 0.25 m along the
    link towards the ball) written as 64-gon triangles. coal's distance from it to the floor equals the
    closed-form distance of the true cylinder (its lowest end circle) to within the tessellation's sagitta
    r (1 - cos(pi / 64)) = 36 um, at poses clear of the floor."""
    radius, length, segments = 0.03, 0.25, 64
    _, model = _mesh_arm(tmp_path, radius, length, segments)
    q = np.radians([[0.0, 0.0], [0.0, 30.0], [0.0, -40.0], [10.0, 20.0], [20.0, -60.0], [-30.0, 75.0]])
    mesh = [c for c in robot_capsules(model, q, DEFAULT_CELL) if c.body == 2]
    assert len(mesh) == 1 and type(mesh[0].shape).__name__.startswith("BVHModel")
    floor = _cell_shapes(Cell(stand_radius=0.0), np.zeros(3))
    height = _distances(_Shapes(mesh), [], floor, [(0, 0)], len(q))[:, 0]
    frames = link_frames(model, q)[:, 1]  # link 2's frame: the mesh's
    axis = frames[:, :3, 0]
    ends = np.stack([frames[:, :3, 3], frames[:, :3, 3] + length * axis])  # (2, poses, 3)
    lowest = ends[..., 2].min(axis=0) - radius * np.sqrt(1.0 - axis[:, 2] ** 2)
    sagitta = radius * (1 - math.cos(math.pi / segments))
    assert np.all(lowest > 0.01), lowest
    above = height - lowest
    assert np.all(above >= -1e-6) and np.all(above <= sagitta + 1e-6), (above, sagitta)
    assert above.max() > 0.5 * sagitta  # the tessellation shows: not the true cylinder


@pytest.mark.parametrize("side, clean", [(0.035, True), (0.025, False)])
def test_check_program_measures_a_urdf_mesh_link(tmp_path, capsys, side, clean):
    """check-program on a program of the mesh arm (link 2 level along x, 30 mm mesh radius; the capsule it
    would otherwise get is 44 mm): a post beside link 2, its face ``side`` m from the link's axis. At 35 mm
    the mesh is clear by the closed form's 5 mm, to the tessellation (36 um), and the program checks clean;
    at 25 mm it goes 5 mm in and check-program exits 1 naming link 2 and the post."""
    radius, length, segments = 0.03, 0.25, 64
    path, model = _mesh_arm(tmp_path, radius, length, segments)
    ball = forward(model, np.zeros(2))[:3, 3]
    fixture = ball + (0.25, 0.0, 0.0)  # the rod level, on along the link
    lines = [f"# robot = {path}", "# tip = ball_link", f"# fixture = {', '.join(map(str, fixture))}",
             "# rod_length = 0.25", "q1,q2,kind,spiral,target", "0.0,0.0,dock,-1,0", "0.0,0.0,spiral,0,1",
             "0.0,0.0,dock,-1,2"]
    csv = tmp_path / "mesh.csv"
    csv.write_text("\n".join(lines) + "\n")
    cell = tmp_path / "cell.toml"
    cell.write_text(f"[[box]]\nname = 'post'\nmin = [0.55, {side}, 0.25]\nmax = [0.7, 0.1, 0.35]\n")
    code = main(["check-program", str(csv), "--cell", str(cell)])
    out = capsys.readouterr().out
    assert "the URDF's collision geometry for base, link 1, link 2" in out
    if clean:
        assert code == 0 and "collisions: none" in out, out
        mm = float(re.search(r"smallest clearance (\S+) mm \(link 2 vs box 'post'", out)[1])
        want = (side - radius) * 1e3
        assert want - 0.05 <= mm <= want + radius * (1 - math.cos(math.pi / segments)) * 1e3 + 0.05, (mm, want)
    else:
        assert code == 1 and "link 2 vs box 'post'" in out, out
