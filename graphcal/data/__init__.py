"""Data in and out: the dataset contract (experiment.toml + poses.csv), CSV tables, socket imports, result-JSON reading, model export."""
