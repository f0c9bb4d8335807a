"""Outlets of the hub: what the estimates are published through (web API, zenoh, recorder, report)."""
