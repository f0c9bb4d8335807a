"""The compass guard: the field's inclination from our attitude (checked with scipy), the
strength and dip checks, and the innovation gate's three ways out."""

import math

import numpy as np
from hypothesis import given
from mavkin.kinematics.compass import CompassGuard
from scipy.spatial.transform import Rotation

from .conftest import unit_quaternions

FIELD_NED = np.array([0.24, 0.05, 0.53])  # gauss: about CMAC's, pointing down 65.8 deg


def guard(**kw):
    args = dict(reject=0.25, dip_reject=math.radians(10.0), rate=0.001, gate=math.radians(25.0),
                gate_gps_s=5.0, gate_timeout=60.0)  # fmt: skip
    args.update(kw)
    return CompassGuard(**args)


def body(field_ned, q):
    """The field in body axes for attitude q (scalar first, [NB] = R(q)), with scipy."""
    r = Rotation.from_quat([q[1], q[2], q[3], q[0]])
    return r.inv().apply(field_ned)


@given(unit_quaternions())
def test_the_usual_inclination_is_the_fields_whatever_the_attitude(q):
    g = guard()
    assert g.check(body(FIELD_NED, q), q, aligned=False) is False
    dip = math.atan2(FIELD_NED[2], math.hypot(FIELD_NED[0], FIELD_NED[1]))
    assert abs(g.dip - dip) < 1e-9 and abs(g.norm - np.linalg.norm(FIELD_NED)) < 1e-12


def test_a_field_off_in_strength_or_dip_is_refused_and_the_usual_one_is_not():
    q = [math.cos(0.3), 0.0, 0.0, math.sin(0.3)]  # yawed 34 deg
    g = guard()
    g.check(body(FIELD_NED, q), q, aligned=True)  # the first sample sets the usual values
    assert g.check(body(FIELD_NED * 1.1, q), q, aligned=True) is False
    assert abs(g.deviation - 0.1) < 1e-9
    assert g.check(body(FIELD_NED * 1.3, q), q, aligned=True) is True
    # the same strength, tilted 15 deg towards the horizontal: the dip is off
    tilted = Rotation.from_euler("y", 15, degrees=True).apply(FIELD_NED)
    assert g.check(body(tilted, q), q, aligned=True) is True
    assert g.check(body(FIELD_NED, q), q, aligned=True) is False


def test_the_gate_holds_a_jump_until_the_gps_or_the_timeout_opens_it():
    big, dt = math.radians(40.0), 0.1
    g = guard()
    assert g.gate(big, dt, initialising=True, ours_wrong=None) is False  # start-up: followed
    assert g.gate(math.radians(5.0), dt, False, None) is False  # inside the gate
    assert g.gate(big, dt, False, None) is True  # a jump: held
    assert g.gate(big, dt, False, math.radians(-20.0)) is True  # the GPS says the compass lies
    assert g.gate(big, dt, False, math.radians(5.0)) is True  # too little to say ours is wrong
    assert g.gate(big, dt, False, math.radians(20.0)) is False  # the GPS says ours is wrong
    held = [g.gate(big, dt, False, None) for _ in range(int(60.0 / dt) + 5)]
    assert held[0] is True and held[-1] is False  # after 60 s, followed anyway
