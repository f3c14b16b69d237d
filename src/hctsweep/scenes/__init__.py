"""Scene builders: pure functions from a config to an initial particle state."""
