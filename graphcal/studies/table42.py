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

from graphcal.estimation.options import SolveOptions
from graphcal.estimation.solve import solve
from graphcal.program.options import ProgramOptions
from graphcal.program.passes import make_program
from graphcal.program.program import Program
from graphcal.program.spirals import spacing_for_poses
from graphcal.protocol import Reportable
from graphcal.simulation.program_run import simulate_program
from graphcal.simulation.shadow import THESIS_TABLE_4_1

#: Row order of thesis Table 4.2.
TABLE_4_2_ROWS = tuple(f"{k}{i}" for k in ("a", "d", "alpha", "theta") for i in range(1, 7))
#: The scale chain of thesis section 3.4 for the IRB140 (the non-zero lengths the rod scales).
SCALE_CHAIN = ("a1", "a2", "d4", "d6")
#: Columns: (noise label, rod known).
CASES = (("N1", True), ("N2", True), ("N1", False), ("N2", False))


@dataclass(frozen=True)
class Table42Options:
    """The study. Lengths in m, angles in rad.

    Attributes
    ----------
    robot : robot spec (default the IRB140, as in the thesis)
    errors : the shadow robot's errors (default thesis Table 4.1)
    noise : (N1, N2) encoder noise std, rad
    seeds : one run per seed and noise level (noise, fixture guesses)
    fixtures : the two fixture centres, m (their distance fixes the scale)
    rod_length : m
    distance_sigma : std of the measured fixture distance, m
    n_poses : recorded poses per run over both fixtures (sets the target
        spacing); None keeps ``program.spiral.spacing``
    program : the program for each fixture (spirals, IK options)
    """

    robot: str = "irb140"
    errors: Mapping[str, float] = field(default_factory=lambda: dict(THESIS_TABLE_4_1))
    noise: tuple[float, float] = (1e-4, 1e-3)
    seeds: tuple[int, ...] = (1, 2, 3)
    fixtures: tuple[tuple[float, float, float], ...] = ((0.40, -0.15, 0.35), (0.35, -0.30, 0.20))
    rod_length: float = 0.245
    distance_sigma: float = 1e-6
    n_poses: int | None = None
    program: ProgramOptions = ProgramOptions()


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
            f"unreachable program targets left out: {', '.join(map(str, self.unreachable)) or 'none'}.",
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

    def std_ratio(self, noise: str = "N1") -> pd.Series:
        """Mean reported std with the rod unknown over the same with it known, per free parameter."""
        s = self.summary
        free = ~s[f"{noise} known fixed"].astype(bool)
        return (s.loc[free, f"{noise} unknown std"] / s.loc[free, f"{noise} known std"]).rename("std ratio")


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
    prog_opts = options.program
    if options.n_poses is not None:
        per_fixture = options.n_poses / len(options.fixtures)
        spacing = spacing_for_poses(int(math.ceil(per_fixture)), len(prog_opts.directions), prog_opts.spiral,
                                    options.rod_length)
        prog_opts = replace(prog_opts, spiral=replace(prog_opts.spiral, spacing=spacing))
    programs: list[Program] = [make_program(options.robot, f, options.rod_length, prog_opts) for f in options.fixtures]
    records = []
    statuses = []
    n_poses = 0
    for seed in options.seeds:
        for label, sigma in zip(("N1", "N2"), options.noise, strict=True):
            sim = simulate_program(programs, errors=options.errors, noise=sigma, seed=seed,
                                   rod_length=options.rod_length, distance_sigma=options.distance_sigma)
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

