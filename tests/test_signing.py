"""MAVLink 2 signing with pymavlink as the other side: keys, what we send, what we accept."""

import hashlib
import time

import pytest
from mavkin.ingest import Ingestor
from mavkin.mavlink.framing import Framer
from mavkin.mavlink.signing import SigningKeyError, load_key, now_timestamp, strip_setup_signing
from mavkin.sources.link import LinkSource
from pymavlink.dialects.v20 import ardupilotmega as mavlink

KEY = hashlib.sha256(b"correct horse battery staple").digest()


def test_keys_from_raw_bytes_hex_or_a_passphrase(tmp_path):
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    hexf = tmp_path / "hex.key"
    hexf.write_text(KEY.hex() + "\n")
    phrase = tmp_path / "phrase.key"
    phrase.write_text("correct horse battery staple\n")
    assert load_key(str(raw)) == load_key(str(hexf)) == load_key(str(phrase)) == KEY
    with pytest.raises(SigningKeyError) as info:
        load_key(str(tmp_path / "missing.key"))
    assert "missing.key" in str(info.value)


def _vehicle(key, sysid=1):
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = now_timestamp()
    return mav


def _hb(mav):
    return mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav)


def test_signed_only_accepts_our_key_and_counts_the_rest():
    ing = Ingestor(signed_only=KEY)
    good, unsigned, stranger = _vehicle(KEY), _vehicle(None), _vehicle(b"\x01" * 32)
    first = _hb(good)
    for data in (first, _hb(good), _hb(unsigned), _hb(stranger), first):  # first again: replayed
        ing.feed(data, time.time())
    assert ing.stats.messages["HEARTBEAT"] == 2  # only the two good ones went on
    assert dict(ing.stats.signing) == {"unsigned": 1, "bad signature": 1, "replayed": 1}
    assert KEY.hex() not in repr(ing._signatures) and str(KEY) not in repr(ing._signatures)
    # nothing unsigned changes state: a sender of another sysid makes no vehicle entry
    out = ing.feed(_hb(_vehicle(None, sysid=9)) + _hb(_vehicle(b"\x01" * 32, sysid=8)), time.time())
    assert out == [] and set(ing.vehicles) == {1}


def test_what_we_send_is_signed_with_the_key(tmp_path):
    class Capture:
        describe = "capture"
        status = "up"

        def __init__(self):
            self.sent = []

        def send(self, data):
            self.sent.append(data)

        def recv(self, timeout):
            return b""

        def close(self):
            pass

    cap = Capture()
    src = LinkSource("udpin:127.0.0.1:1", transport=cap, signing_key=KEY)
    src._heartbeat()
    (data,) = cap.sent
    peer = mavlink.MAVLink(None)
    peer.signing.secret_key = KEY
    msg = peer.decode(bytearray(data))  # pymavlink checks the signature
    assert msg.get_type() == "HEARTBEAT" and msg._signed
    wrong = mavlink.MAVLink(None)
    wrong.signing.secret_key = b"\x02" * 32
    with pytest.raises(mavlink.MAVError):
        wrong.decode(bytearray(data))


def test_setup_signing_never_reaches_a_recording():
    mav = _vehicle(None, sysid=255)
    msg = mav.setup_signing_encode(1, 1, list(KEY), now_timestamp()).pack(mav)
    (frame,) = Framer().feed(msg)
    assert frame.msgid == 256 and not strip_setup_signing(frame)
    (hb,) = Framer().feed(_hb(mav))
    assert strip_setup_signing(hb)


def test_signed_only_without_a_key_is_a_clear_error():
    import subprocess
    import sys

    res = subprocess.run(
        [sys.executable, "-m", "mavkin", "run", "sim", "--no-zenoh", "--signed-only"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert res.returncode == 2 and "--signing-key" in res.stderr and "Traceback" not in res.stderr


def test_with_signed_only_an_unsigned_sender_cannot_take_the_udpin_link(tmp_path):
    """An unsigned sender's HEARTBEAT comes first, from another address (sysid 2); the
    signed vehicle's after it. The link locks onto the signed vehicle: it hears our
    HEARTBEATs and stream requests, the impostor hears nothing."""
    import socket

    from .live import Mavkin, free_port, wait_for

    keyfile = tmp_path / "link.key"
    keyfile.write_text(KEY.hex())
    port = free_port(socket.SOCK_DGRAM)
    socks = []
    for _ in range(2):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.settimeout(0.05)
        socks.append(s)
    impostor, vehicle = socks
    bad, good = _vehicle(None, sysid=2), _vehicle(KEY)
    heard = {"impostor": [], "vehicle": []}

    def listen():
        for name, s in (("impostor", impostor), ("vehicle", vehicle)):
            try:
                heard[name].append(s.recv(65535))
            except TimeoutError:
                pass

    with Mavkin("run", f"udpin:127.0.0.1:{port}", "--signing-key", str(keyfile),
                "--signed-only", "--no-zenoh") as mk:  # fmt: skip
        mk.wait_up()
        impostor.sendto(_hb(bad), ("127.0.0.1", port))
        time.sleep(0.2)  # the impostor is heard first: it had its chance to take the lock
        for _ in range(30):  # 3 s of both talking
            impostor.sendto(_hb(bad), ("127.0.0.1", port))
            vehicle.sendto(_hb(good), ("127.0.0.1", port))
            listen()
            time.sleep(0.05)
        wait_for(lambda: listen() or heard["vehicle"], 5, what="mavkin to answer the vehicle")
    assert heard["impostor"] == []
    framer = Framer()
    frames = [f for d in heard["vehicle"] for f in framer.feed(d)]
    assert {f.sysid for f in frames} == {255} and any(f.msgid == 0 for f in frames)
