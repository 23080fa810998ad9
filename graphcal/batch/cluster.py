"""Running a batch on an existing Dask distributed cluster (``graphcal batch --scheduler``).

Its own module because importing ``dask.distributed`` takes about 1.3 s:
:func:`graphcal.batch.runner.run_batch` loads this module only when a
scheduler is given.
"""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING, Sequence

from dask.distributed import Client, as_completed
from distributed.comm import connect

from graphcal.batch.options import BatchOptions
from graphcal.batch.worker import DatasetEntry, Done, _worker_failure, one_line, solve_one
from graphcal.errors import GraphcalError

if TYPE_CHECKING:  # pragma: no cover
    from graphcal.batch.runner import _Progress

SCHEDULER_TIMEOUT = 10


def _probe_scheduler(address: str) -> None:
    """Open and close one plain TCP comm to the scheduler; raise OSError/ValueError when it does not answer.

    A ``Client`` that fails to connect lingers and blocks the interpreter's
    exit for another 20 s while it tries to close; probing first avoids
    creating one. Secure addresses (``tls://``, ``wss://``) need the
    security settings ``Client`` reads from the Dask configuration and go
    straight to it.
    """
    if address.startswith(("tls://", "wss://")):
        return
    try:
        asyncio.get_running_loop()
        return  # inside an event loop (a notebook): asyncio.run is not allowed, let Client connect
    except RuntimeError:
        pass
    async def probe() -> None:
        comm = await connect(address, timeout=SCHEDULER_TIMEOUT)
        await comm.close()

    asyncio.run(probe())


def run_dask(entries: Sequence[DatasetEntry], options: BatchOptions, done: Done, progress: _Progress) -> None:
    address = str(options.scheduler)
    try:
        _probe_scheduler(address)
        client = Client(address, timeout=f"{SCHEDULER_TIMEOUT}s", set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, ValueError for a bad address
        raise GraphcalError(f"--scheduler {address}: cannot connect ({one_line(exc)})") from None
    with client:
        futures = {
            client.submit(solve_one, e.dataset, options.solve, options.exclude_outliers, pure=False): e
            for e in entries
        }
        progress.start()
        try:
            for fut in as_completed(list(futures), loop=client.loop):
                e = futures[fut]
                try:
                    outcome = fut.result()
                except Exception as exc:  # noqa: BLE001 - a worker lost, a task that could not be unpickled
                    outcome = _worker_failure(e.dataset, exc)
                done(e.index, outcome)
        except BaseException:
            client.cancel(list(futures))
            raise

