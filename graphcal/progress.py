"""Progress on stderr for long commands, only when a person is watching (tqdm underneath).

A command that can run longer than a few seconds (a large solve, a report,
a program, a cross-validation, a batch) shows what it is doing with
:func:`progress`. Nothing is shown when stderr is not a terminal (a pipe,
a file, a test, a batch worker), so scripts and logs see only the
command's own output; ``GRAPHCAL_PROGRESS=1`` forces it on and ``0`` off
(a command's ``--progress/--no-progress`` flag wins over both). The bar
is cleared when the step ends, appears only for a step that takes longer
than ``delay`` seconds on a terminal, and runs without tqdm's monitor
thread (the process stays single-threaded, which forked batch workers
need).
"""

from __future__ import annotations

import os
import sys
from typing import Any

from tqdm import tqdm


def progress_enabled(enabled: bool | None = None) -> bool:
    """Whether to show progress: ``enabled`` if given, else ``GRAPHCAL_PROGRESS`` (1/0), else stderr is a terminal."""
    if enabled is not None:
        return enabled
    forced = os.environ.get("GRAPHCAL_PROGRESS", "").strip()
    if forced in ("0", "1"):
        return forced == "1"
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):
        return False


class _Bar(tqdm):  # type: ignore[misc]
    """A tqdm bar without tqdm's monitor thread."""

    monitor_interval = 0


class _Silent:
    """What :func:`progress` returns when nothing is shown: the same calls, doing nothing."""

    disable = True  # as a disabled tqdm bar says

    def update(self, n: int = 1) -> None:
        pass

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> "_Silent":
        return self

    def __exit__(self, *exc: object) -> None:
        pass


def progress(label: str, total: int | None = None, unit: str = "it", enabled: bool | None = None,
             delay: float | None = None) -> Any:
    """A progress bar ``graphcal LABEL`` on stderr (a tqdm bar, or a silent stand-in).

    Use as ``with progress("solve", unit="iteration") as bar: bar.update(1)``.
    ``total`` None counts without an end. ``delay`` (s) before the bar
    appears defaults to 2 s on a terminal, 0 when forced on elsewhere.
    """
    if not progress_enabled(enabled):
        return _Silent()
    tty = bool(getattr(sys.stderr, "isatty", lambda: False)())
    return _Bar(total=total, desc=f"graphcal {label}", unit=f" {unit}", file=sys.stderr, leave=False,
                delay=(2.0 if tty else 0.0) if delay is None else delay, mininterval=0.5, dynamic_ncols=tty)
