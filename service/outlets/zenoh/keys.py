"""The zenoh key space (prefix ``mavkin`` unless ``--zenoh-prefix``)::

{prefix}/vehicle/{sysid}/estimate/attitude    own estimate
{prefix}/vehicle/{sysid}/autopilot/attitude   what the autopilot reported
{prefix}/vehicle/{sysid}/onboard_dcm/attitude the autopilot's onboard DCM (AHRS2), about 10 Hz
{prefix}/vehicle/{sysid}/error/attitude       own minus autopilot
{prefix}/vehicle/{sysid}/truth/attitude       simulator truth, when the source has it
{prefix}/vehicle/{sysid}/estimate/position    dead reckoning
{prefix}/vehicle/{sysid}/gps                  GPS fix as received
{prefix}/vehicle/{sysid}/alert                divergence alerts as they start and end
{prefix}/vehicle/{sysid}/status               link, rates, estimator health (1 Hz)
{prefix}/vehicle/{sysid}/autopilot/message    the autopilot's STATUSTEXT, EKF flag and sensor changes
{prefix}/vehicle/{sysid}/event                reboots, link changes, filter ready, ...
{prefix}/vehicle/{sysid}/state                queryable: latest of all above
{prefix}/vehicle/{sysid}/alive                liveliness token
"""

from __future__ import annotations

from mavkin.vehicle.updates import EVENT_KINDS

SUFFIX = {
    "estimate": "estimate/attitude",
    "autopilot": "autopilot/attitude",
    "onboard_dcm": "onboard_dcm/attitude",
    "error": "error/attitude",
    "truth": "truth/attitude",
    "position": "estimate/position",
    "gps": "gps",
    "alert": "alert",
    "status": "status",
    "autopilot_message": "autopilot/message",
    **{k: "event" for k in EVENT_KINDS if k not in ("alert", "autopilot_message")},
}
KIND_OF = {v: k for k, v in SUFFIX.items() if v != "event"}
HIGH_RATE = frozenset({"estimate", "autopilot", "onboard_dcm", "error", "truth"})


def vehicle_key(prefix: str, sysid: int, suffix: str) -> str:
    return f"{prefix}/vehicle/{sysid}/{suffix}"


def parse_vehicle_key(prefix: str, key: str) -> tuple[int, str] | None:
    """``(sysid, suffix)`` of a key in our space, or None."""
    head = f"{prefix}/vehicle/"
    if not key.startswith(head):
        return None
    sysid, _, suffix = key[len(head) :].partition("/")
    if not sysid.isdigit() or not suffix:
        return None
    return int(sysid), suffix
