"""A second sender with the vehicle's system id whose ATTITUDE runs ahead holds the
autopilot reference: that is reported as an alert while it goes on, never silently."""

from mavkin.session import Session
from mavkin.sim import Simulator
from pymavlink.dialects.v20 import ardupilotmega as mavlink


def _frames_with_a_spoofer(start_s: float, end_s: float, ahead_ms: int, seconds: float):
    """The simulator's frames, and from ``start_s`` to ``end_s`` after each of its
    ATTITUDE a forged one ``ahead_ms`` ahead of it, level and still (a frozen vehicle)."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    forger = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    for t, raw in Simulator(scenario="square", seed=1).frames(seconds):
        yield t, raw
        if not start_s <= t < end_s:
            continue
        for msg in parser.parse_buffer(raw) or []:
            if msg.get_type() == "ATTITUDE":
                fake = forger.attitude_encode(msg.time_boot_ms + ahead_ms, 0, 0, 0, 0, 0, 0)
                yield t, fake.pack(forger)


def _alerts(session: Session, frames) -> list[dict]:
    heard = []
    session.hub.subscribe(lambda s, u: heard.append(u.payload()) if u.kind == "alert" else None)
    session.feed(frames)
    return [a for a in heard if a["axis"] == "stream_conflict"]


def test_a_second_sender_of_attitude_ahead_of_the_vehicle_raises_an_alert_until_it_stops():
    alerts = _alerts(Session(), _frames_with_a_spoofer(20.0, 35.0, 300, 60.0))
    assert [a["state"] for a in alerts] == ["start", "end"], alerts
    start, end = alerts
    assert 20.0 <= start["start_s"] <= 21.0, start
    assert "second sender" in start["cause"] and "ATTITUDE" in start["cause"]
    assert "0.2" in start["cause"] or "0.3" in start["cause"]  # how far behind: 0.28-0.30 s
    assert 35.0 + 9.0 <= end["end_s"] <= 35.0 + 12.0, end  # quiet 10 s: over


def test_duplicated_or_slightly_reordered_frames_are_no_conflict():
    # the same frames twice (two radios into one ground station), and a 50 ms lag
    frames = list(Simulator(scenario="square", seed=1).frames(30.0))
    doubled = [f for pair in zip(frames, frames, strict=True) for f in pair]
    assert _alerts(Session(), doubled) == []
    assert _alerts(Session(), _frames_with_a_spoofer(5.0, 25.0, -50, 30.0)) == []
