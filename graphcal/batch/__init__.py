"""Many datasets at once: the batch runner, its summary table, fleet statistics."""
