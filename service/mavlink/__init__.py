"""The MAVLink wire format: framing, payload decoding, message names and enums from pymavlink."""
