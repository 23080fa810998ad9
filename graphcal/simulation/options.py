"""Defaults of the simulators: plain data, cheap to import (the command line reads them)."""

#: Default number of poses of a simulated verification, per path kind.
DEFAULT_POSES = {"square": 40, "random": 50}
