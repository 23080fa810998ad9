"""Built-in robot models, one TOML file each, every file citing its source."""
