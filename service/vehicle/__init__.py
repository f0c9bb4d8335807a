"""The per-vehicle pipeline: our own estimation, comparisons with the autopilot and truth, alerts."""
