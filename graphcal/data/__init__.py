"""Data in and out: the dataset and result contract (``docs/dataset-format.md``).

- ``dataset``: a dataset in memory, validated when made (``Dataset.from_arrays``) or read
  (``load_dataset``: ``experiment.toml`` + ``poses.csv``);
- ``experiment``: ``experiment.toml``'s tables checked (``Experiment.from_mapping``);
- ``write``: the one writer of a dataset directory (``write_dataset``);
- ``tables``: the CSV reader every file format uses (errors name file, row, column);
- ``info``: a plain-text summary of a dataset;
- ``sockets``: socket recordings imported as a dataset;
- ``setup_checks``: an ``experiment.toml``'s set-up checked against what a cell can hold;
- ``compliance``: the joint compliance correction (eq. 5.1) with friction (eq. 3.6) filtered out;
- ``results``: reading a result JSON;
- ``export``: a calibrated model as robot TOML, URDF, a table of changes.
"""
