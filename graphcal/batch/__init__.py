"""Many datasets at once: ``options`` (plain data), ``worker`` (one dataset's solve), ``runner``
(sequential, processes), ``cluster`` (Dask, loaded only for ``--scheduler``), ``summary`` (the summary table),
``fleet`` (one robot type across a fleet).
"""
