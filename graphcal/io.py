"""Atomic file and directory output: a reader never sees a half-written result."""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator, Mapping

from graphcal.errors import GraphcalError


def atomic_write(path: Path | str, data: str | bytes) -> Path:
    """Write text or bytes to ``path`` through a temporary file in the same directory.

    The file appears complete or not at all; an existing file is replaced
    only once the new content is on disk.
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise GraphcalError(f"{path}: directory {path.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual permissions
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def check_outputs(outputs: Mapping[str, Path | str | None]) -> None:
    """Refuse bad output paths before any work is done: ``{flag: path}``, None for a flag not given.

    Each path's directory must exist and the path must not be a directory;
    two flags may not name the same file (one would overwrite the other).
    """
    seen: dict[Path, str] = {}
    for flag, path in outputs.items():
        if path is None:
            continue
        path = Path(path)
        if not path.parent.is_dir():
            raise GraphcalError(f"{path}: {flag} directory {path.parent} does not exist")
        if path.is_dir():
            raise GraphcalError(f"{path}: {flag} is a directory; give a file name")
        key = path.resolve()
        if key in seen:
            raise GraphcalError(f"{path}: {seen[key]} and {flag} name the same file")
        seen[key] = flag



def json_number(value: float | None) -> float | None:
    """A finite float for JSON, or None (JSON has no NaN or infinity)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None




def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_directory(path: Path | str, overwrite: bool = False) -> Iterator[Path]:
    """Build a directory under a temporary name, then move it into place.

    Yields the temporary directory to fill. On success it is renamed to
    ``path``; on any error it is removed and ``path`` is left as it was.
    A non-empty existing ``path`` is refused unless ``overwrite``.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise GraphcalError(f"{path}: exists and is not a directory")
    if path.is_dir() and any(path.iterdir()) and not overwrite:
        raise GraphcalError(f"{path}: directory exists and is not empty (use --overwrite to replace it)")
    parent = path.parent
    if not parent.is_dir():
        raise GraphcalError(f"{path}: parent directory {parent} does not exist")
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if path.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=parent))
        os.rmdir(old)
        os.replace(path, old)
    os.replace(tmp, path)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
