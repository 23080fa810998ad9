"""``graphcal batch`` in which the solve of a dataset named ``held*`` does not end by itself.

A test's stand-in for a long solve, so that it can signal or kill the batch,
or one of its workers, while solves run, without racing the batch's end::

    python -c "from tests.held_batch import main; main()" BATCH-ARGUMENTS...   (cwd: the repository)

Every other dataset is solved by graphcal's own :func:`solve_one`. A held
solve first creates ``HELD_MARKERS/<name>.<pid>`` (the environment's
``HELD_MARKERS`` directory; ``pid`` is the process holding it, a worker with
``--jobs``), then sleeps until it is killed. With ``HELD_ONCE=1`` a dataset
is held only on its first attempt: once a marker of it exists, it is solved.

The command starts with SIGINT's default handler whatever its parent
ignored (a background job's shell ignores SIGINT), as a command typed at a
terminal has it.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import graphcal.batch.pool
import graphcal.batch.runner
from graphcal.batch.worker import solve_one

#: The command line that runs this module (append the ``graphcal batch`` arguments; cwd: the repository).
COMMAND = [sys.executable, "-c", "from tests.held_batch import main; main()"]


def held_solve_one(dataset: str, *args):
    name = Path(dataset).name
    markers = Path(os.environ["HELD_MARKERS"])
    if name.startswith("held") and not (os.environ.get("HELD_ONCE") == "1" and list(markers.glob(f"{name}.*"))):
        (markers / f"{name}.{os.getpid()}").touch()
        while True:
            time.sleep(60)
    return solve_one(dataset, *args)


def main() -> None:
    signal.signal(signal.SIGINT, signal.default_int_handler)
    graphcal.batch.pool.solve_one = held_solve_one
    graphcal.batch.runner.solve_one = held_solve_one
    from graphcal.cli import main as graphcal_main

    sys.exit(graphcal_main(["batch", *sys.argv[1:]]))
