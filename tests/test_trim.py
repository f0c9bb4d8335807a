"""The autopilot's board-to-vehicle trim (ArduPilot's AHRS_TRIM_X / _Y): our attitude,
made from the board's IMU samples, is turned into the vehicle's as ArduPilot turns its
own estimate before it reports it (mavkin.vehicle.trim)."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from scipy.spatial.transform import Rotation

from .conftest import shared_log

HOVER = "copter_real_ardudiscuss_pixhawk_althold_hover.bin"


def _dcm(q):
    """[NB] of a scalar-first quaternion, by scipy."""
    return Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()


@pytest.mark.parametrize("seed", range(6))
def test_the_vehicles_attitude_is_the_boards_times_the_trims_transpose(seed):
    """AP_AHRS: ``dcm_vehicle = dcm_board * from_euler(trim_x, trim_y, 0)^T``, with
    ``from_euler`` the 3-2-1 body-to-earth matrix; here by scipy, at any attitude."""
    from mavkin.vehicle.trim import BoardTrim

    rng = np.random.default_rng(seed)
    board = Rotation.random(random_state=rng)
    tx, ty = rng.uniform(-0.15, 0.15, 2)
    trim = BoardTrim()
    trim.set("AHRS_TRIM_X", tx)
    trim.set("AHRS_TRIM_Y", ty)
    x, y, z, w = board.as_quat()
    got = _dcm(trim.vehicle([w, x, y, z]))
    t = Rotation.from_euler("ZYX", [0.0, ty, tx]).as_matrix()
    assert np.allclose(got, board.as_matrix() @ t.T, atol=1e-12)


def test_the_boards_rates_turned_move_the_vehicles_attitude_as_the_boards_moves():
    """A step of the board's attitude at its rates, turned into the vehicle's, is the
    vehicle's attitude stepped at the rates turned (the propagators run so)."""
    from mavkin.kinematics.propagators import QuaternionPropagator
    from mavkin.vehicle.trim import BoardTrim

    trim = BoardTrim()
    trim.set("AHRS_TRIM_X", 0.05)
    trim.set("AHRS_TRIM_Y", -0.08)
    x, y, z, w0 = Rotation.from_euler("ZYX", [70, 12, -25], degrees=True).as_quat()
    w = (0.9, -0.4, 1.3)
    board = QuaternionPropagator([w0, x, y, z])
    vehicle = QuaternionPropagator(trim.vehicle([w0, x, y, z]))
    for _ in range(100):
        board.step(*w, 0.01)
        vehicle.step(*trim.rates(w), 0.01)
    assert np.allclose(_dcm(vehicle.q), _dcm(trim.vehicle(board.q)), atol=1e-12)
    assert not np.allclose(trim.rates(w), w, atol=1e-3)


def test_no_trim_is_the_boards_own_and_a_trim_is_at_most_ardupilots_limit():
    from mavkin.vehicle.trim import TRIM_LIMIT_RAD, BoardTrim

    trim = BoardTrim()
    q = [0.9, 0.1, -0.3, 0.2]
    assert trim.vehicle(q) is q and trim.summary() is None and trim.rates((1, 2, 3)) == (1, 2, 3)
    trim.set("AHRS_TRIM_X", 1.0)  # far beyond the 10 deg ArduPilot allows
    assert trim.roll == TRIM_LIMIT_RAD == math.radians(10.0)
    trim.set("AHRS_TRIM_X", 0.0)
    assert trim.vehicle(q) is q
    with pytest.raises(ValueError, match="AHRS_TRIM_Z"):
        trim.set("AHRS_TRIM_Z", 0.1)


def test_a_trim_in_a_tlogs_param_value_turns_ours(tmp_path):
    """A ground station's parameter fetch puts AHRS_TRIM_X / _Y in a tlog (PARAM_VALUE):
    the trim is said in analyze's JSON and turns ours. The simulator's board is its
    vehicle's, so a trim of 1.5 deg it does not have moves ours 1.5 deg from the
    autopilot's in roll, the other way, on average."""
    from mavkin.commands.analyze import analyze
    from mavkin.sim import Simulator
    from mavkin.sim.simulator import EPOCH0
    from mavkin.sources.tlog import TlogWriter

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    tx = math.radians(1.5)
    params = [
        mav.param_value_encode(b"AHRS_TRIM_X", tx, mavlink.MAV_PARAM_TYPE_REAL32, 900, 1),
        mav.param_value_encode(b"AHRS_TRIM_Y", 0.0, mavlink.MAV_PARAM_TYPE_REAL32, 900, 2),
    ]
    paths = {}
    for name, extra in (("plain", []), ("trimmed", params)):
        paths[name] = str(tmp_path / f"{name}.tlog")
        w = TlogWriter(paths[name])
        for i, (t, raw) in enumerate(Simulator(scenario="square", seed=2).frames(60.0)):
            w.write(EPOCH0 + t, raw)
            if i == 50:
                for p in extra:
                    w.write(EPOCH0 + t, p.pack(mav))
        w.close()
    from mavkin.vehicle.series import SERIES_COLUMNS, series_rows

    out = {}
    for name, path in paths.items():
        r = analyze(path, progress=False, keep_pipelines=True)
        rows = list(series_rows(r["_pipelines"][1].series))
        col = {c: np.array([np.nan if v is None else v for v in (row[i] for row in rows)])
               for i, c in enumerate(SERIES_COLUMNS)}  # fmt: skip
        d = np.degrees(col["own_roll"] - col["ap_roll"])
        out[name] = (r["vehicles"][0]["attitude"]["trim"], np.nanmean(d))
    assert out["plain"][0] is None
    assert out["trimmed"][0] == {"roll_deg": 1.5, "pitch_deg": 0.0, "from": "AHRS_TRIM"}
    # level flight: the vehicle's roll is the board's less the trim
    assert out["trimmed"][1] - out["plain"][1] == pytest.approx(-1.5, abs=0.05), out


def test_on_the_real_hover_log_ours_and_the_ekf_differ_by_no_more_than_the_samples_allow():
    """The ArduDiscuss hover's board is trimmed -0.80 deg in roll and 0.95 in pitch (its
    PARM, read here with pymavlink): ours against the EKF settled, measured 0.28 / 0.25
    deg; without the trim 0.93 / 1.01, a constant -0.89 / 0.97 in every sample."""
    from mavkin.commands.analyze import analyze
    from pymavlink import DFReader

    path = shared_log(HOVER)
    r = DFReader.DFReader_binary(path)
    trim = {}
    while (m := r.recv_match(type="PARM")) is not None:
        if m.Name in ("AHRS_TRIM_X", "AHRS_TRIM_Y"):
            trim[m.Name] = m.Value
    from mavkin.commands.analyze import format_table

    report = analyze(path, progress=False)
    a = report["vehicles"][0]["attitude"]
    assert "ours turned by the board's trim (AHRS_TRIM, roll -0.80, pitch 0.95 deg)" in (
        format_table(report)
    )
    assert a["trim"] == {"roll_deg": round(math.degrees(trim["AHRS_TRIM_X"]), 3),
                         "pitch_deg": round(math.degrees(trim["AHRS_TRIM_Y"]), 3),
                         "from": "AHRS_TRIM"}  # fmt: skip
    s = a["vs_autopilot"]["settled"]
    assert s["roll_rms_deg"] <= 0.4 and s["pitch_rms_deg"] <= 0.4, s
