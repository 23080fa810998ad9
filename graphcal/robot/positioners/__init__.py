"""Built-in external positioners, one TOML file each (:mod:`graphcal.robot.positioner`)."""
