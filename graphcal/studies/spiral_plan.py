"""The spiral program (thesis 4.2) as one planning call: the spirals' shape, the passes, the recorded targets.

:func:`plan_spirals` is what ``graphcal program --pattern spirals`` runs (through
:func:`graphcal.studies.program_plan.plan_program`): spirals of targets on the ball-bar sphere about
:attr:`SpiralPlan.directions`, in both wrist configurations unless asked for one (or the flipped wrist
leaves the limits), in the fewest passes that complete, and, unless every target is recorded
(:attr:`SpiralPlan.record_all` or a :attr:`SpiralPlan.spacing`), ``poses`` recorded targets chosen among
:data:`graphcal.program.options.POOL_FACTOR` times as many planned ones
(:func:`graphcal.studies.pose_choice.choose_recorded`). SI units: m, rad.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

from graphcal.errors import param
from graphcal.program.options import (
    BOTH_WRISTS_SPACING,
    DEFAULT_DIRECTIONS,
    DEFAULT_POSES,
    FAVOURED,
    POOL_FACTOR,
    ProgramError,
    ProgramOptions,
    SpiralOptions,
)
from graphcal.program.passes import program_or_one_wrist, short_reason
from graphcal.program.program import Program
from graphcal.program.spirals import options_for_poses
from graphcal.robot.geometry import default_fixture_candidates
from graphcal.robot.model import RobotModel
from graphcal.studies.pose_choice import choose_recorded


@dataclass(frozen=True)
class SpiralPlan:
    """The shape of a spiral program: where its spirals go, how they are run and which targets are recorded.

    ``directions`` (unit vectors from the fixture; None: :data:`graphcal.program.options.DEFAULT_DIRECTIONS`),
    the spirals' ``radius`` (rad) and ``density`` (revolutions), their ``spacing`` (m between targets; None:
    :data:`graphcal.program.options.BOTH_WRISTS_SPACING` with both wrists, else :class:`SpiralOptions`'s), the tool's
    ``orientation_limit`` and ``orientation_rate`` and its ``roll_limit`` and ``roll_rate`` (rad), ``wrist``
    (``"both"`` or ``"one"``), ``favour`` (the parameters the recorded targets are chosen for), ``record_all``
    (every planned target recorded), ``one_pass`` (no split into passes).
    """

    directions: tuple[tuple[float, float, float], ...] | None = None
    radius: float = SpiralOptions.radius
    density: float = SpiralOptions.density
    spacing: float | None = None
    orientation_limit: float = SpiralOptions.orientation_limit
    orientation_rate: float = SpiralOptions.orientation_rate
    roll_limit: float = ProgramOptions.roll_limit
    roll_rate: float = ProgramOptions.roll_rate
    wrist: str = "both"
    favour: tuple[str, ...] = FAVOURED
    record_all: bool = False
    one_pass: bool = False

    @property
    def choosing(self) -> bool:
        """Whether the recorded targets are chosen among denser spirals (not every target recorded)."""
        return not self.record_all and self.spacing is None

    def recorded(self, poses: int | None) -> int | None:
        """The recorded poses asked for: ``poses``, or :data:`graphcal.program.options.DEFAULT_POSES` when choosing,
        else None (all)."""
        return poses if poses is not None else DEFAULT_POSES if self.choosing else None

    def options(self, base: ProgramOptions, poses: int | None, rod_length: float) -> ProgramOptions:
        """``base`` (the dock, limits, joint step, cardan limit) with this plan's spirals and passes, the spacing
        chosen for ``poses`` recorded poses (:func:`graphcal.program.spirals.options_for_poses`)."""
        directions = tuple(self.directions) if self.directions else DEFAULT_DIRECTIONS
        passes = 2 if self.wrist == "both" else 1
        spacing = (self.spacing if self.spacing is not None
                   else BOTH_WRISTS_SPACING if passes == 2 else SpiralOptions.spacing)
        spiral = SpiralOptions(radius=self.radius, density=self.density, spacing=spacing,
                               orientation_limit=self.orientation_limit, orientation_rate=self.orientation_rate)
        options = replace(base, directions=directions, spiral=spiral, roll_limit=self.roll_limit,
                          roll_rate=self.roll_rate, wrist=self.wrist, split=not self.one_pass)
        wanted = self.recorded(poses)
        if wanted is None:
            return options
        if wanted < len(directions) * passes:
            raise ProgramError(f"{param('n_poses')} {wanted}: need at least one pose per spiral "
                               f"({len(directions) * passes})")
        return options_for_poses(options, wanted * (POOL_FACTOR if self.choosing else 1), rod_length)


def plan_spirals(model: RobotModel, spec: str, fixture: Sequence[float] | None, rod_length: float,
                 plan: SpiralPlan = SpiralPlan(), base: ProgramOptions = ProgramOptions(), poses: int | None = None,
                 noise: float | Sequence[float] = 1e-4) -> tuple[Program, ProgramOptions]:
    """The spiral program of ``plan`` at ``fixture`` (None: the first of the robot's default centres whose
    program completes, named in the program's ``choice_note``), and the options it was planned with.

    An incomplete program (a dock unreachable) comes back as it is (:attr:`Program.incomplete` says why).
    """
    options = plan.options(base, poses, rod_length)
    single = replace(plan, wrist="one").options(base, poses, rod_length)
    centres = [tuple(fixture)] if fixture is not None else default_fixture_candidates(model)
    program, tried, options = program_or_one_wrist(model, centres, rod_length, options, single, spec)
    if plan.choosing and not program.incomplete:
        program = choose_recorded(program, plan.recorded(poses), noise=noise, favour=plan.favour,
                                  motion_spacing=options.motion_spacing)
    if tried and not program.incomplete:
        skipped = "; ".join(f"({', '.join(f'{c:g}' for c in centre)}) m: {short_reason(why)}" for centre, why in tried)
        note = (f"default fixture: {len(tried)} centre(s) gave no complete program ({skipped}); using "
                f"({', '.join(f'{c:g}' for c in program.fixture)}) m")
        program = replace(program, choice_note="; ".join(filter(None, [program.choice_note, note])))
    return program, options
