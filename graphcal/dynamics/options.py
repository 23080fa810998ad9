"""Defaults of the clamping and friction fits: plain data, cheap to import (the command line reads them)."""

#: Default band: points with |tau| below this fraction of the joint's max |tau| are dropped.
DEFAULT_BAND = 0.3
