"""Writing a command's outputs: one atomic set, then one ``wrote FILE`` line per file."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Mapping

from graphcal.io import write_outputs
from graphcal.protocol import provenance


def write(outputs: Mapping[Path | str, str | bytes], notes: Mapping[Path | str, str] | None = None) -> list[Path]:
    """Write ``{path: content}`` all or none (:func:`graphcal.io.write_outputs`), then print ``wrote PATH[: NOTE]``.

    ``notes`` adds what a file is (``{path: "robot TOML of irb140"}``).
    Nothing is printed for a command given no output flag.
    """
    notes = {Path(k): v for k, v in (notes or {}).items() if k is not None}
    written = write_outputs(outputs)
    for path in written:
        note = notes.get(Path(path))
        print(f"wrote {path}: {note}" if note else f"wrote {path}")
    return written


def stamp(args: argparse.Namespace) -> dict[str, Any]:
    """The provenance of this command's JSON files: version, the command line as given, the time."""
    stamped = getattr(args, "provenance", None)
    return stamped if stamped is not None else provenance(getattr(args, "command_line", None))
