"""Thesis Table 4.2 reproduced: the IRB140 simulation under two noise levels, rod known and unknown.

The thesis (section 4.3) gives the shadow IRB140 the errors of Table 4.1
(a1, a2, a3, d4, d6), runs a spiral program, adds Gaussian encoder noise of
N1 = 100 urad or N2 = 1 mrad to every joint reading and identifies all
parameters with the ball-bar length known and unknown. Its claims:

1. with N1 the identified errors are close to the truth;
2. with N2 the identification is clearly worse;
3. an unknown rod length hurts only the parameters of the scale chain
   (section 3.4: a1, a2, d4, d6 with the rod and the fixture), the rest
   are unchanged.

Here every run is a program from :mod:`graphcal.program` (spirals, IK of
the nominal robot), run by the shadow robot (:func:`graphcal.program.simulate_program`)
and solved with :func:`graphcal.estimation.solve.solve`, over several seeds (noise,
fixture guess), so the table shows mean +/- spread instead of one draw.

The tool. The thesis's Table 4.2 shows where its ball was: with the rod
unknown, its solution is the known-rod one scaled (one sphere cannot tell a
robot from the same robot scaled, section 3.4), so every length ``L`` of the
scale chain goes to ``s L``. a1, a2 and d4 (70, 360, 380 mm nominal) give
``s - 1 = 3.10e-5`` (N1) and ``6.42e-4`` (N2) alike, and the d6 column then
gives the length it scales: 265.5 mm (N1) and 265.6 mm (N2)
(:func:`thesis_ball_distance`), the ball about 266 mm along z6 from joint 5,
that is d6 (65 mm) plus a tool of 200.5 mm. The study gives the robot that
tool (:data:`THESIS_TOOL`; graphcal's built-in IRB 140 has the ball at the
flange). With the ball that far out the wrist sits 0.51 m from the fixture
along the rod, so the spirals point up and back towards the robot
(:data:`THESIS_DIRECTIONS`), the fixtures stand out in front of it, and every
spiral is run in both wrist configurations (thesis 6.1): with these, every
target of both programs is reachable and both programs are clear of the
default cell (the floor, the robot's own links). :meth:`Table42.thesis_report`
prints graphcal's table beside the thesis's.

Scale. With the rod unknown, one sphere cannot tell a robot from the
same robot scaled (thesis 3.4) and graphcal refuses a problem whose scale
nothing fixes. The thesis's "unknown rod" result relied on an exactly known
relative distance; here the cell has **two fixtures** with their centre
distance measured to ``distance_sigma`` (a ``[[fixture_distance]]``, 1 um
by default), one program per fixture. The known-rod column solves the
*same* datasets (same readings, same two fixtures and distance) with the
rod held at its true length (``SolveOptions(rod="fixed")``), the unknown
column estimates it (``rod="free"``): the only difference between the
columns is what is known about the rod.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Mapping

import numpy as np
import pandas as pd

from graphcal.errors import GraphcalError
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.solve import solve
from graphcal.program.options import ProgramOptions
from graphcal.program.passes import make_program
from graphcal.program.program import Program
from graphcal.program.spirals import spacing_for_poses
from graphcal.protocol import Reportable
from graphcal.robot.files import load_robot
from graphcal.simulation.program_run import simulate_program
from graphcal.simulation.shadow import THESIS_TABLE_4_1

#: Row order of thesis Table 4.2.
TABLE_4_2_ROWS = tuple(f"{k}{i}" for k in ("a", "d", "alpha", "theta") for i in range(1, 7))
#: The scale chain of thesis section 3.4 for the IRB140 (the non-zero lengths the rod scales).
SCALE_CHAIN = ("a1", "a2", "d4", "d6")
#: Columns: (noise label, rod known).
CASES = (("N1", True), ("N2", True), ("N1", False), ("N2", False))

#: Thesis Table 4.2 as printed: the identified errors (identified - nominal) per case, in :data:`CASES`
#: order (N1 known, N2 known, N1 unknown, N2 unknown); lengths in um, angles in urad. Rows not listed
#: are 0.00 in every column (d1, d3, d5, alpha6, theta1, theta5, theta6: held fixed).
THESIS_TABLE_4_2_PRINTED: dict[str, tuple[float, float, float, float]] = {
    "a1": (137.02, 27.41, 139.2, 72.36), "a2": (335.48, 266.90, 346.65, 498.18),
    "a3": (39.00, -248.51, 39.00, -248.67), "a4": (-21.4, -235.76, -21.4, -235.91),
    "a5": (8.00, 68.49, 8.00, 68.54), "a6": (-9.92, -192.09, -9.92, -192.21),
    "d2": (9.25, 62.48, 9.25, 62.48), "d4": (641.03, 471.67, 652.83, 715.92),
    "d6": (277.92, 164.30, 286.16, 334.90),
    "alpha1": (7.56, 342.00, 7.56, 342.00), "alpha2": (-41.28, -938.37, -41.28, -938.37),
    "alpha3": (28.35, 94.58, 28.35, 94.64), "alpha4": (45.41, 177.71, 45.42, 177.71),
    "alpha5": (-104.48, -387.90, -104.48, -387.90),
    "theta2": (59.81, -77.31, 59.81, -77.31), "theta3": (-90.51, -558.28, -90.51, -558.28),
    "theta4": (-89.00, -795.57, -89.00, -795.57),
}
#: The IRB 140's nominal a1, a2, d4 (m, thesis Table B.4), the scale chain's lengths without d6.
SCALE_NOMINAL = {"a1": 0.070, "a2": 0.360, "d4": 0.380}
#: The thesis's tool (the ball centre in the flange frame, m): d6 plus this is the
#: :func:`thesis_ball_distance` of thesis Table 4.2 (265.5 mm from N1, 265.6 mm from N2; 200.5 mm tool).
THESIS_TOOL = (0.0, 0.0, 0.2005)
#: Spiral directions (from the fixture centre, base frame) of the study's programs: up and back
#: towards the robot, where the wrist of a ball 266 mm out on z6 can follow the tool tilts.
THESIS_DIRECTIONS: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.0, 1.0), (-0.819, 0.0, 0.574), (-0.41, 0.71, 0.574), (-0.41, -0.71, 0.574), (0.3, 0.0, 0.954),
)


def thesis_ball_distance(noise: str = "N1") -> float:
    """The ball's distance along z6 from joint 5 (d6 plus the tool, m) that thesis Table 4.2 implies.

    With the rod unknown the thesis's solution is its known-rod one scaled by
    ``s``: a length ``L + e_known`` becomes ``L + e_unknown = s (L + e_known)``.
    a1, a2 and d4 give ``s - 1 = sum(e_unknown - e_known) / sum(L + e_known)``
    (3.10e-5 for N1, 6.42e-4 for N2, each of the three alike); d6's columns
    then give its length: ``L6 = (e_unknown - e_known) / (s - 1) - e_known``.
    ``noise`` is ``"N1"`` or ``"N2"`` (which pair of columns).
    """
    if noise not in ("N1", "N2"):
        raise GraphcalError(f"noise must be 'N1' or 'N2', got {noise!r}")
    known, unknown = (0, 2) if noise == "N1" else (1, 3)
    table = {k: (v[known] * 1e-6, v[unknown] * 1e-6) for k, v in THESIS_TABLE_4_2_PRINTED.items()}
    scale = (sum(table[n][1] - table[n][0] for n in SCALE_NOMINAL)
             / sum(length + table[n][0] for n, length in SCALE_NOMINAL.items()))
    e_known, e_unknown = table["d6"]
    return (e_unknown - e_known) / scale - e_known


def thesis_table_4_2() -> pd.DataFrame:
    """Thesis Table 4.2 in SI units (m, rad): index :data:`TABLE_4_2_ROWS`, one column per case (``"N1 known"``...)."""
    cols = [f"{n} {'known' if k else 'unknown'}" for n, k in CASES]
    rows = [[v * 1e-6 for v in THESIS_TABLE_4_2_PRINTED.get(name, (0.0,) * 4)] for name in TABLE_4_2_ROWS]
    return pd.DataFrame(rows, index=pd.Index(TABLE_4_2_ROWS, name="parameter"), columns=cols)


@dataclass(frozen=True)
class Table42Options:
    """The study. Lengths in m, angles in rad.

    Attributes
    ----------
    robot : robot spec (default the IRB140, as in the thesis)
    tool : the ball centre in the flange frame, m (default :data:`THESIS_TOOL`, the thesis's);
        None: the robot file's
    errors : the shadow robot's errors (default thesis Table 4.1)
    noise : (N1, N2) encoder noise std, rad
    seeds : one run per seed and noise level (noise, fixture guesses)
    fixtures : the two fixture centres, m (their distance fixes the scale)
    rod_length : m
    distance_sigma : std of the measured fixture distance, m
    n_poses : recorded poses per run over both fixtures, about (sets the target
        spacing; with ``program.wrist == "both"`` each target is recorded in both
        wrists); None keeps ``program.spiral.spacing``
    program : the program for each fixture (spirals, IK options; default
        :data:`THESIS_DIRECTIONS`)
    """

    robot: str = "irb140"
    tool: tuple[float, float, float] | None = THESIS_TOOL
    errors: Mapping[str, float] = field(default_factory=lambda: dict(THESIS_TABLE_4_1))
    noise: tuple[float, float] = (1e-4, 1e-3)
    seeds: tuple[int, ...] = (1, 2, 3)
    fixtures: tuple[tuple[float, float, float], ...] = ((0.55, 0.0, 0.10), (0.50, -0.10, 0.30))
    rod_length: float = 0.245
    distance_sigma: float = 1e-6
    n_poses: int | None = None
    program: ProgramOptions = ProgramOptions(directions=THESIS_DIRECTIONS, wrist="both")


@dataclass(frozen=True, eq=False)
class Table42(Reportable):
    """The study's result.

    Attributes
    ----------
    runs : DataFrame, one row per (seed, noise, rod, parameter): ``seed``,
        ``noise`` ("N1"/"N2"), ``rod`` ("known"/"unknown"), ``parameter``,
        ``truth``, ``estimate`` (identified error = estimate - nominal),
        ``stddev`` (reported), ``fixed``; SI units.
    summary : DataFrame indexed by parameter (thesis order), columns
        ``truth`` and, per case ``"N1 known"`` ..., ``<case> mean``,
        ``<case> spread`` (std over seeds), ``<case> std`` (mean reported
        std); SI units.
    options : Table42Options
    n_poses : recorded poses per run
    statuses : solver status of every run
    unreachable : unreachable (left-out) targets of each fixture's program
    """

    runs: pd.DataFrame
    summary: pd.DataFrame
    options: Table42Options
    n_poses: int
    statuses: tuple[str, ...]
    unreachable: tuple[int, ...] = ()

    def table(self) -> pd.DataFrame:
        """Per parameter and case, SI: :attr:`summary`."""
        return self.summary

    def report(self) -> str:
        """The table in the thesis's layout: um for lengths, urad for angles, mean +/- spread over seeds."""
        width = 21
        head = f"{'':8} {'':>9} | {'Known rod':^{2 * width + 1}} | {'Unknown rod':^{2 * width + 1}}"
        cols = " ".join(f"{c.split()[0]:>{width}}" for c in self._case_names()[:2])
        cols2 = " ".join(f"{c.split()[0]:>{width}}" for c in self._case_names()[2:])
        lines = [
            "Thesis Table 4.2: identified errors of the simulated IRB140 (identified - nominal), "
            f"mean +/- spread over {len(self.options.seeds)} seed(s), {self.n_poses} recorded poses per run;",
            f"N1 = {self.options.noise[0] * 1e6:g} urad, N2 = {self.options.noise[1] * 1e6:g} urad encoder noise; "
            f"lengths in um, angles in urad; (fixed) = held at nominal; {len(self.options.fixtures)} fixtures, "
            f"unreachable program targets left out: {', '.join(map(str, self.unreachable)) or 'none'}; "
            f"tool {'of the robot file' if self.options.tool is None else [round(v, 6) for v in self.options.tool]} m.",
            head,
            f"{'Param.':8} {'error':>9} | {cols} | {cols2}",
        ]
        for name in TABLE_4_2_ROWS:
            row = self.summary.loc[name]
            scale = 1e6
            cells = []
            for case in self._case_names():
                if bool(row[f"{case} fixed"]):
                    cells.append(f"{'(fixed)':>{width}}")
                else:
                    mean, spread = row[f"{case} mean"] * scale, row[f"{case} spread"] * scale
                    cells.append(f"{mean:>10.2f} +/- {spread:<6.2f}".rjust(width))
            lines.append(f"{name:8} {row['truth'] * scale:>9.2f} | {' '.join(cells[:2])} | {' '.join(cells[2:])}")
        return "\n".join(lines) + "\n"

    @staticmethod
    def _case_names() -> list[str]:
        return [f"{n} {'known' if k else 'unknown'}" for n, k in CASES]

    def rms_error(self, noise: str, rod: str, names: tuple[str, ...] | None = None) -> float:
        """RMS over runs and free parameters of (identified - true) error, lengths in um, angles in urad."""
        df = self.runs[(self.runs["noise"] == noise) & (self.runs["rod"] == rod) & ~self.runs["fixed"]]
        if names is not None:
            df = df[df["parameter"].isin(names)]
        return float(np.sqrt(np.mean(((df["estimate"] - df["truth"]) * 1e6) ** 2)))

    def rod_shift(self, noise: str, names: tuple[str, ...]) -> float:
        """How far freeing the rod moves the estimates, in known-rod std (RMS over runs and ``names``).

        Both columns solve the same readings, so ``(unknown - known) / std_known``
        isolates what not knowing the rod does; it is large for the scale chain.
        """
        df = self.runs[(self.runs["noise"] == noise) & ~self.runs["fixed"] & self.runs["parameter"].isin(names)]
        known = df[df["rod"] == "known"].set_index(["seed", "parameter"])
        unknown = df[df["rod"] == "unknown"].set_index(["seed", "parameter"])
        shift = (unknown["estimate"] - known["estimate"]) / known["stddev"]
        return float(np.sqrt(np.mean(shift**2)))

    def beside_thesis(self) -> pd.DataFrame:
        """graphcal's table beside the thesis's, SI: per case ``<case> mean``, ``<case> spread`` (graphcal's,
        over seeds) and ``<case> thesis`` (thesis Table 4.2, one run), with ``truth`` and ``fixed``."""
        thesis = thesis_table_4_2()
        out = pd.DataFrame({"truth": self.summary["truth"]})
        for case in self._case_names():
            out[f"{case} mean"] = self.summary[f"{case} mean"]
            out[f"{case} spread"] = self.summary[f"{case} spread"]
            out[f"{case} thesis"] = thesis[case]
        out["fixed"] = self.summary[[f"{c} fixed" for c in self._case_names()]].all(axis=1)
        return out

    def thesis_ratio(self, noise: str, rod: str, kind: str | None = None) -> float:
        """graphcal's RMS error over the thesis's, one case: (identified - true) error RMS over the runs and
        the free parameters (``kind`` ``"length"`` or ``"angle"``: those only), against the same RMS of the
        thesis's Table 4.2 column (one run). About 1 when the two simulations identify equally well."""
        names = [n for n in TABLE_4_2_ROWS if not self.summary.loc[n, f"{noise} {rod} fixed"]]
        if kind is not None:
            if kind not in ("length", "angle"):
                raise GraphcalError(f"kind must be 'length', 'angle' or None, got {kind!r}")
            names = [n for n in names if n.startswith(("alpha", "theta")) == (kind == "angle")]
        thesis = thesis_table_4_2().loc[names, f"{noise} {rod}"] - self.summary.loc[names, "truth"]
        return self.rms_error(noise, rod, tuple(names)) / float(np.sqrt(np.mean((thesis * 1e6) ** 2)))

    def thesis_report(self) -> str:
        """graphcal's Table 4.2 beside the thesis's: per case graphcal's mean (over seeds) and the thesis's
        value, um and urad, and per case the ratio of the RMS errors (:meth:`thesis_ratio`)."""
        side = self.beside_thesis()
        tool = ("the robot file's" if self.options.tool is None
                else f"[{', '.join(f'{v * 1e3:g}' for v in self.options.tool)}] mm")
        lines = [
            f"Thesis Table 4.2 beside graphcal's: tool {tool} (ball centre in the flange frame), "
            f"{self.n_poses} recorded poses per run, graphcal's mean over {len(self.options.seeds)} seed(s) "
            "| the thesis's (one run);",
            "identified - nominal, lengths in um, angles in urad; (fixed) = held at nominal.",
            f"{'':8} {'':>8} | " + " | ".join(f"{c:^17}" for c in self._case_names()),
            f"{'Param.':8} {'error':>8} | " + " | ".join(f"{'graphcal':>8} {'thesis':>8}" for _ in CASES),
        ]
        for name in TABLE_4_2_ROWS:
            row = side.loc[name]
            if bool(row["fixed"]):
                cells = [f"{'(fixed)':>8} {row[f'{c} thesis'] * 1e6:>8.2f}" for c in self._case_names()]
            else:
                cells = [f"{row[f'{c} mean'] * 1e6:>8.2f} {row[f'{c} thesis'] * 1e6:>8.2f}" for c in self._case_names()]
            lines.append(f"{name:8} {row['truth'] * 1e6:>8.2f} | " + " | ".join(cells))
        ratios = []
        for label, known in CASES:
            rod = "known" if known else "unknown"
            ratios.append(f"{label} {rod} {self.thesis_ratio(label, rod, 'length'):.2f} / "
                          f"{self.thesis_ratio(label, rod, 'angle'):.2f}")
        lines.append("RMS error graphcal / thesis, lengths / angles: " + "; ".join(ratios))
        return "\n".join(lines) + "\n"

    def std_ratio(self, noise: str = "N1") -> pd.Series:
        """Mean reported std with the rod unknown over the same with it known, per free parameter."""
        s = self.summary
        free = ~s[f"{noise} known fixed"].astype(bool)
        return (s.loc[free, f"{noise} unknown std"] / s.loc[free, f"{noise} known std"]).rename("std ratio")


def table42_programs(options: Table42Options = Table42Options()) -> list[Program]:
    """The study's programs, one per fixture, planned for the robot with :attr:`Table42Options.tool`."""
    prog_opts = options.program
    if options.n_poses is not None:
        per_fixture = options.n_poses / len(options.fixtures) / (2 if prog_opts.wrist == "both" else 1)
        spacing = spacing_for_poses(int(math.ceil(per_fixture)), len(prog_opts.directions), prog_opts.spiral,
                                    options.rod_length)
        prog_opts = replace(prog_opts, spiral=replace(prog_opts.spiral, spacing=spacing))
    if options.tool is None:
        return [make_program(options.robot, f, options.rod_length, prog_opts) for f in options.fixtures]
    tool = tuple(float(v) for v in options.tool)
    model = replace(load_robot(options.robot), tool=tool)
    return [replace(make_program(model, f, options.rod_length, prog_opts), robot=options.robot, tool=tool)
            for f in options.fixtures]


def table_4_2(options: Table42Options = Table42Options(), workdir: Path | str | None = None) -> Table42:
    """Run the Table 4.2 study.

    Parameters
    ----------
    options : Table42Options
    workdir : not used (the simulated datasets are made in memory); accepted so existing calls still run

    Returns
    -------
    Table42 with the per-run records, the summary and the text table.
    """
    programs = table42_programs(options)
    records = []
    statuses = []
    n_poses = 0
    for seed in options.seeds:
        for label, sigma in zip(("N1", "N2"), options.noise, strict=True):
            sim = simulate_program(programs, errors=options.errors, noise=sigma, seed=seed,
                                   rod_length=options.rod_length, distance_sigma=options.distance_sigma,
                                   own_tool=options.tool is not None)
            n_poses = int(sim.q_true.shape[0])
            dataset = sim.dataset(path=f"s{seed}_{label}")
            for known in (True, False):
                result = solve(dataset, SolveOptions(rod="fixed" if known else "free"))
                statuses.append(result.status)
                table = result.table()
                for name in TABLE_4_2_ROWS:
                    records.append({
                        "seed": seed, "noise": label, "rod": "known" if known else "unknown",
                        "parameter": name, "truth": float(options.errors.get(name, 0.0)),
                        "estimate": float(table.loc[name, "deviation"]),
                        "stddev": float(table.loc[name, "stddev"]), "fixed": bool(table.loc[name, "fixed"]),
                    })
    runs = pd.DataFrame.from_records(records)
    summary = pd.DataFrame(index=pd.Index(TABLE_4_2_ROWS, name="parameter"))
    summary["truth"] = [float(options.errors.get(n, 0.0)) for n in TABLE_4_2_ROWS]
    for label, known in CASES:
        case = f"{label} {'known' if known else 'unknown'}"
        df = runs[(runs["noise"] == label) & (runs["rod"] == ("known" if known else "unknown"))]
        g = df.groupby("parameter")
        summary[f"{case} mean"] = g["estimate"].mean()
        summary[f"{case} spread"] = g["estimate"].std(ddof=1).fillna(0.0) if len(options.seeds) > 1 else 0.0
        summary[f"{case} std"] = g["stddev"].mean()
        summary[f"{case} fixed"] = g["fixed"].all()
    return Table42(runs=runs, summary=summary, options=options, n_poses=n_poses, statuses=tuple(statuses),
                   unreachable=tuple(len(p.unreachable) for p in programs))

