"""Many datasets at once: ``options`` (plain data), ``worker`` (one dataset's solve), ``runner``
(the batch, sequential), ``pool`` (the ``--jobs`` worker processes), ``interrupts`` (SIGINT, SIGTERM),
``cluster`` (Dask, loaded only for ``--scheduler``), ``summary`` (the summary table), ``fleet`` (one robot
type across a fleet).
"""
