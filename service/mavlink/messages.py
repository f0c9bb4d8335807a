"""Message names and ids, and the MAVLink enum values mavkin uses, from pymavlink's dialect
(never re-declared by hand)."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as dialect

MSG_NAME: dict[int, str] = {mid: cls.msgname for mid, cls in dialect.mavlink_map.items()}
MSG_ID: dict[str, int] = {name: mid for mid, name in MSG_NAME.items()}

MAV_TYPE_FIXED_WING = dialect.MAV_TYPE_FIXED_WING
MAV_TYPE_QUADROTOR = dialect.MAV_TYPE_QUADROTOR
MAV_TYPE_GCS = dialect.MAV_TYPE_GCS
MAV_TYPE_GROUND_ROVER = dialect.MAV_TYPE_GROUND_ROVER
MAV_TYPE_SURFACE_BOAT = dialect.MAV_TYPE_SURFACE_BOAT
MAV_AUTOPILOT_INVALID = dialect.MAV_AUTOPILOT_INVALID
MAV_COMP_ID_AUTOPILOT1 = dialect.MAV_COMP_ID_AUTOPILOT1
MAV_CMD_SET_MESSAGE_INTERVAL = dialect.MAV_CMD_SET_MESSAGE_INTERVAL
MAV_CMD_REQUEST_MESSAGE = dialect.MAV_CMD_REQUEST_MESSAGE
MAV_RESULT_ACCEPTED = dialect.MAV_RESULT_ACCEPTED
MAV_RESULT_DENIED = dialect.MAV_RESULT_DENIED
MAV_RESULT_TEMPORARILY_REJECTED = dialect.MAV_RESULT_TEMPORARILY_REJECTED
MAV_RESULT_UNSUPPORTED = dialect.MAV_RESULT_UNSUPPORTED
