"""Uncertainty predicted before measuring: what a program will identify, and how well.

A program's nominal targets are where the robot will be. Linearised there,
with the joint noise the encoders will have, the solve's own covariance is
the uncertainty every free parameter will have after the program is run:
the measurement noise enters the sphere residuals through the joint
Jacobian exactly as it will in the real solve, and the errors of the real
robot move the poses by far less than what would change the Jacobian.

:func:`predict` makes the program's recorded targets a noise-free dataset
(the nominal robot exactly on its sphere, the fixture where the program was
made for) and runs :func:`graphcal.estimation.solve.solve` on it: GTSAM's
Levenberg-Marquardt stops at once (the start is the solution) and
``gtsam.Marginals`` gives the covariance the real solve will report (it is
not scaled: the covariance is scaled up only by a reduced chi-square above 1).
Nothing is measured. SI units: m, rad.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

from graphcal.errors import GraphcalError, param
from graphcal.estimation.identifiability import Observability, observability
from graphcal.estimation.options import SolveOptions
from graphcal.lazy import estimation_graph, estimation_solve
from graphcal.lazy import pandas as pd
from graphcal.program.program import Program
from graphcal.protocol import Reportable, dataclass_from
from graphcal.robot.model import is_angle
from graphcal.simulation.program_run import ProgramLike, _as_programs, simulate_program
from graphcal.studies.positioner_plan import positioner_dataset


@dataclass(frozen=True)
class Prediction(Reportable):
    """The uncertainty a program will give, before it is run.

    ``std`` maps every estimated name (free robot parameters, fixture
    coordinates, the rod when estimated) to its predicted marginal standard
    deviation (m or rad); ``condition_number`` and ``observability`` are those
    of the data's column-scaled Jacobian (the solve's rank check), ``rank`` its
    rank of ``n_params``.
    """

    robot: str
    n_poses: int
    noise: tuple[float, ...]
    std: dict[str, float]
    rank: int
    n_params: int
    condition_number: float
    observability: Observability
    fixed: tuple[str, ...]
    #: with a positioner: which of its parameters the stations identify and which they cannot (held at
    #: nominal, each with its tie); () otherwise
    positioner_note: tuple[str, ...] = ()

    def worst(self) -> tuple[str, float]:
        """The robot parameter with the largest predicted std relative to its kind's unit (um or mrad)."""
        robot = {n: s for n, s in self.std.items() if not n.startswith("fixture") and n != "rod_length"}
        return max(robot.items(), key=lambda kv: kv[1]) if robot else ("", float("nan"))

    def table(self) -> pd.DataFrame:
        """One row per estimated quantity: predicted std in SI units and in um or mrad."""
        names = list(self.std)
        return pd.DataFrame({
            "std": [self.std[n] for n in names],
            "unit": ["rad" if is_angle(n) else "m" for n in names],
            "std_um_or_mrad": [self.std[n] * (1e3 if is_angle(n) else 1e6) for n in names],
        }, index=pd.Index(names, name="name"))

    def report(self) -> str:
        o = self.observability
        noise = ", ".join(f"{v * 1e6:g}" for v in sorted(set(self.noise)))
        lines = [f"[[Prediction]] {self.robot}: {self.n_poses} recorded poses, joint noise {noise} urad, "
                 "from the program's nominal poses (nothing measured)",
                 f"    rank               = {self.rank} of {self.n_params}",
                 f"    condition number   = {self.condition_number:.4g} (column-scaled Jacobian of the data)",
                 f"    observability      = O1 {o.o1:.4g}, O2 {o.o2:.4g}, O3 {o.o3:.4g}, O4 {o.o4:.4g}; {o.verdict}",
                 f"    fixed              = {', '.join(self.fixed) or 'none'}",
                 *[f"    {line}" for line in self.positioner_note],
                 "[[Predicted std]] (lengths in um, angles in mrad)"]
        width = max((len(n) for n in self.std), default=4)
        for name, s in self.std.items():
            unit, k = ("mrad", 1e3) if is_angle(name) else ("um", 1e6)
            lines.append(f"    {name:<{width}} {s * k:10.4g} {unit}")
        return "\n".join(lines) + "\n"

    def _repr_html_(self) -> str:
        return f"<pre>{html.escape(self.report())}</pre>\n{self.table().to_html()}"

    def to_json(self) -> dict:
        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {"robot": self.robot, "n_poses": self.n_poses, "noise": list(self.noise),
                "std": {n: num(s) for n, s in self.std.items()}, "rank": self.rank, "n_params": self.n_params,
                "condition_number": num(self.condition_number), "observability": self.observability.to_json(),
                "fixed": list(self.fixed), "positioner_note": list(self.positioner_note)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Prediction:
        """The prediction :meth:`to_json` wrote (a condition number written as null is infinite)."""
        cond = data["condition_number"]
        return dataclass_from(cls, data, condition_number=math.inf if cond is None else float(cond),
                              observability=Observability.from_json(data["observability"]),
                              positioner_note=tuple(data.get("positioner_note", ())))


def predict(programs: ProgramLike | Sequence[ProgramLike], noise: float | Sequence[float] = 1e-4,
            options: SolveOptions = SolveOptions(), rod_length_sigma: float | None = None, *,
            positioner: str | None = None, stations: Sequence[Sequence[float]] | None = None,
            gimbal: Sequence[float] | None = None, positioner_noise: float = 0.0) -> Prediction:
    """The stds a solve of ``programs`` (one per fixture) will give at joint noise ``noise`` (rad).

    ``options`` are the solve's (its fixed set, priors, noise model);
    ``rod_length_sigma`` (m) makes the rod a measured prior as in the dataset
    the recording will have (default: known exactly, held fixed). With a
    ``positioner`` the programs are one per station (``stations``, rad) about
    the ``gimbal`` (m, its last frame), and the stds are those of the robot and
    the positioner identified together (:mod:`graphcal.studies.positioner_plan`;
    ``positioner_noise`` rad its encoders'). The positioner's parameters the stations cannot identify (too few
    stations to place its axes and the gimbal point) are held at nominal, each named with its tie in
    ``positioner_note``, and the others predicted.
    """
    progs: list[Program] = _as_programs(programs)
    sim = simulate_program(progs, errors={}, noise=noise, fixture_guess_error=0.0, rod_length_sigma=rod_length_sigma,
                           own_tool=True)
    if positioner is not None:
        if stations is None or gimbal is None:
            raise GraphcalError(f"{param('positioner')}: give the programs' {param('stations')} and the "
                                f"{param('gimbal')}")
        dataset = positioner_dataset(sim, progs, positioner, stations, gimbal, positioner_noise)
        options, note = _held_positioner(dataset, options, len(progs))
    else:
        note = ()
        dataset = sim.dataset(exact=True, path="predicted")  # the nominal poses, on the sphere: no noise drawn
    result = estimation_solve.solve(dataset, options)
    if not result.status.ok:
        raise GraphcalError(f"the program cannot identify the free parameters: {result.message}")
    rank = result.rank
    return Prediction(
        robot=progs[0].robot, n_poses=dataset.n_poses, noise=tuple(float(v) for v in sim.noise_sigma),
        std={n: float(s) for n, s in zip(result.names, result.stddev, strict=True)}, rank=rank.rank,
        n_params=rank.n_params,
        condition_number=rank.condition_number,
        observability=observability(rank.singular_values, result.n_poses), fixed=tuple(result.layout.fixed),
        positioner_note=note,
    )


def station_held(programs: Sequence[ProgramLike], positioner: str, stations: Sequence[Sequence[float]],
                 gimbal: Sequence[float], positioner_noise: float = 0.0) -> tuple[tuple[str, ...], dict[str, str]]:
    """What the solve of a recording of ``programs`` (one per station) will hold of the ``positioner``: its
    whole held set (the default one and the parameters the stations cannot identify, in its parameter
    order) and, for the latter, each one's tie (name -> reason), judged as the solve judges them
    (:func:`graphcal.estimation.graph.positioner_data_fixed`) on the programs' nominal poses."""
    progs: list[Program] = _as_programs(programs)
    sim = simulate_program(progs, errors={}, noise=1e-4, fixture_guess_error=0.0, own_tool=True)
    dataset = positioner_dataset(sim, progs, positioner, stations, gimbal, positioner_noise)
    setup = estimation_graph.decide_setup(dataset)
    return (tuple(f.name for f in setup.positioner_fixed),
            {f.name: f.reason for f in setup.positioner_fixed if f.source == "data"})


def _held_positioner(dataset, options: SolveOptions, n_stations: int) -> tuple[SolveOptions, tuple[str, ...]]:
    """``options`` with the positioner parameters ``dataset``'s stations cannot identify added to the fixed set,
    and the lines that say which are identified and which held (each with its tie). Only exact dependencies
    are held: one the stations see weakly is predicted, its std saying how weakly."""
    setup = estimation_graph.decide_setup(dataset, options)  # the solve's own choice (graph.positioner_data_fixed)
    seen = list(setup.layout.positioner)
    held = [f.name for f in setup.positioner_fixed if f.source == "data"]
    reasons = {f.name: f.reason for f in setup.positioner_fixed}
    lines = [f"positioner: {n_stations} station(s) identify {', '.join(seen) or 'none of its free parameters'}"]
    if held:
        lines.append("positioner: held at nominal, not identifiable from these stations: "
                     + "; ".join(reasons[n].rpartition(": ")[2] for n in held))
        options = replace(options, fix=tuple(options.fix or ()) + tuple(held))
    return options, tuple(lines)


def relative_differences(predicted: Prediction, stddev: dict[str, float]) -> dict[str, float]:
    """``measured / predicted - 1`` per name present in both (a simulated or real run's stds)."""
    return {n: stddev[n] / s - 1.0 for n, s in predicted.std.items() if n in stddev and s > 0}
