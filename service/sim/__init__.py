"""The built-in simulator: deterministic 6-DoF scenarios emitting ArduPilot-like MAVLink."""

from mavkin.sim.scenarios import SCENARIOS, make_scenario
from mavkin.sim.simulator import HOME, SimConfig, Simulator

__all__ = ["HOME", "SCENARIOS", "SimConfig", "Simulator", "make_scenario"]
