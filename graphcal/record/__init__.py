"""Record and calibrate live: a line-protocol server that grows a dataset, and its client.

- ``server``: the recording server (TCP line protocol, one client at a time, every pose on disk before ``ok``);
- ``client``: the robot side of the protocol, for controller bridges;
- ``store``: the dataset a recording grows, never left invalid;
- ``view``: the live terminal view (each free parameter's std against its target);
- ``options``: the server's defaults, cheap to import.
"""

from graphcal.record.client import Client

__all__ = ["Client"]
