"""Parameters a solve moved beyond any plausible error, and the likely cause.

A solve converges to whatever geometry explains the data best; when the
declared rod, the fixture guess or the units are wrong, that geometry can be
far from any real robot while the fit looks good (a rod declared as 0.5 m on
data recorded with a 0.245 m rod: converged, a2 moved by 316 mm). Manufacturing
errors are millimetres and milliradians, well inside the weak priors' scale
(:data:`graphcal.estimation.priors.WEAK_PRIOR_SIGMA`); a move of more than
:data:`FAR` times that scale is not a robot's error, and neither is a fixture
centre more than :data:`FIXTURE_FAR` from its guess.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from graphcal.estimation.layout import fixture_names
from graphcal.estimation.priors import weak_sigma
from graphcal.robot.model import is_angle
from graphcal.units import MM, MRAD

if TYPE_CHECKING:
    from graphcal.estimation.result import CalibrationResult

#: a robot parameter further from nominal than this many weak-prior sigmas (30 mm, 150 mrad) is far
FAR = 3.0
#: a fixture centre further than this from its guess (m) is far: a guess is jogged or measured to millimetres
FIXTURE_FAR = 0.05
#: lengths whose nominal is at least this long (m) say whether every length scaled together
SCALE_LENGTH = 0.05
#: a common length ratio this far from 1 is a scale error, not a geometry
SCALE_RATIO = 0.05


def far_from_nominal(result: "CalibrationResult") -> tuple[str, ...]:
    """Sentences naming what moved too far and its likely cause; empty when nothing did."""
    values = dict(zip(result.names, np.asarray(result.estimates, dtype=float).tolist(), strict=True))
    far = []
    for name in result.layout.free:
        if name.startswith("spring"):
            continue
        dev = values[name] - result.nominal.value(name)
        if abs(dev) > FAR * weak_sigma(name):
            far.append(f"{name} by {dev * MRAD:+.0f} mrad" if is_angle(name) else f"{name} by {dev * MM:+.1f} mm")
    for fid, guess in result.fixture_guess.items():
        names = fixture_names(fid)
        if names[0] not in values:
            continue
        moved = float(np.linalg.norm(np.array([values[n] for n in names]) - np.asarray(guess, dtype=float)))
        if moved > FIXTURE_FAR:
            far.append(f"fixture {fid}'s centre by {moved * MM:.0f} mm from its guess")
    if not far:
        return ()
    return (f"moved far beyond any manufacturing error: {', '.join(far)}; {_cause(result, values)}",)


def _cause(result: "CalibrationResult", values: dict[str, float]) -> str:
    """The likely cause of far moves, from how the lengths moved."""
    lengths = [n for n in result.layout.free if not is_angle(n) and not n.startswith("spring")
               and abs(result.nominal.value(n)) >= SCALE_LENGTH]
    if lengths:
        nominal = np.array([result.nominal.value(n) for n in lengths])
        estimate = np.array([values[n] for n in lengths])
        ratio = float(nominal @ estimate / (nominal @ nominal))
        if (abs(ratio - 1.0) > SCALE_RATIO
                and np.max(np.abs(estimate - ratio * nominal)) < 0.5 * abs(ratio - 1.0) * np.max(np.abs(nominal))):
            scale = result.descriptions.get("scale", "")
            if "rod length" in scale and not result.layout.rod_free:
                return (f"every length came out about {ratio:.3g} times nominal: the declared rod length "
                        f"({result.rod_length:.4g} m) is likely wrong, the data fit a rod of about "
                        f"{result.rod_length / ratio:.4g} m (or the lengths are in other units)")
            return (f"every length came out about {ratio:.3g} times nominal: what fixes the scale "
                    f"({scale or 'nothing'}) is likely wrong, or the lengths are in other units")
    if any(values.get(fixture_names(f)[0]) is not None for f in result.fixture_guess):
        return ("check the fixture guesses (m, in the robot's base frame), the declared rod length and the robot "
                "model (the right robot, joint zeros and directions)")
    return "check the robot model (the right robot, joint zeros and directions) and the units"
