"""The live terminal view of a recording (rich): each free parameter's std against its target, the residual
trend, the poses per fixture. When the output is not a terminal the server prints plain lines instead."""

from __future__ import annotations

from typing import TextIO

from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from graphcal.estimation.live import LiveEstimate
from graphcal.robot.model import is_angle

#: updates of the residual trend shown
TREND = 6


def live_renderable(estimate: LiveEstimate, until: tuple[float, float] | None, trend: list[tuple[int, float]]
                    ) -> Group:
    """The view of one update: a parameter table (std, target, status), the rms trend, poses per fixture.

    Taller than the terminal, rich crops it from the bottom: what must not be missed (the stop rule firing) is
    printed above it (:meth:`LiveView.say`), not in it.
    """
    table = Table(title=f"graphcal record: live estimate at {estimate.n_poses} poses "
                        f"(update {estimate.seconds * 1e3:.0f} ms)", expand=False)
    for column, justify in (("parameter", "left"), ("estimate", "right"), ("std", "right"), ("target", "right"),
                            ("", "left")):
        table.add_column(column, justify=justify)
    for name, value, std in zip(estimate.names, estimate.estimates, estimate.stddev, strict=True):
        if name.startswith("fixture") or name == "rod_length":
            continue
        angle = is_angle(name)
        unit, k = ("mrad", 1e3) if angle else ("um", 1e6)
        target = None if until is None else (until[1] if angle else until[0])
        status = Text("") if target is None else (Text("below", style="green") if std < target
                                                  else Text("above", style="red"))
        table.add_row(name, f"{value:.6g} {'rad' if angle else 'm'}", f"{std * k:.4g} {unit}",
                      "" if target is None else f"{target * k:g} {unit}", status)
    rms = "  ".join(f"{n}: {r * 1e6:.2f} um" for n, r in trend[-TREND:])
    fixtures = ", ".join(f"fixture {fid}: {count}" for fid, count in sorted(estimate.per_fixture.items()))
    lines = [Text(f"residual rms by poses stored  {rms}"),
             Text(f"poses per fixture  {fixtures}; {estimate.outliers} beyond the robust threshold")]
    return Group(table, *lines)


class LiveView:
    """A rich ``Live`` display on a terminal; :meth:`say` prints a message above it."""

    def __init__(self, stream: TextIO, until: tuple[float, float] | None) -> None:
        self.console = Console(file=stream, force_terminal=True)
        self.until = until
        self.trend: list[tuple[int, float]] = []
        self.live = Live(console=self.console, auto_refresh=False, transient=False)
        self.live.start()

    def show(self, estimate: LiveEstimate) -> None:
        self.trend.append((estimate.n_poses, estimate.residual_rms))
        self.live.update(live_renderable(estimate, self.until, self.trend), refresh=True)

    def say(self, text: str) -> None:
        self.console.print(text, markup=False, highlight=False)

    def stop(self) -> None:
        self.live.stop()
