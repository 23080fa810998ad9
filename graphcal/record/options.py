"""Defaults of the recording server: plain data, cheap to import (the command line reads them)."""

from __future__ import annotations

#: Seconds a connected client may send nothing before it is closed and its seat freed.
IDLE_TIMEOUT = 120.0
#: Poses between two live-estimate updates.
UPDATE_EVERY = 50
