"""The latency baseline: the least a Python process can do between a datagram and zenoh.

``python bench/_relay.py UDP_PORT ENDPOINT``: a zenoh client of the router at ENDPOINT
that, for every RAW_IMU datagram from vehicle 1 arriving on 127.0.0.1:UDP_PORT, puts
``{"t": time_usec in s}`` on vehicle 1's estimate key at once: no parsing beyond the
header, no estimation, no hub, no thread hand-over. What ``mavkin run`` takes on top of
this is its own share of the latency.
"""

from __future__ import annotations

import json
import os
import socket
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]
sys.path.insert(0, os.path.dirname(_HERE))

from mavkin.outlets.zenoh.options import ZenohOptions, open_session  # noqa: E402

from bench._live import raw_imu_time_usec  # noqa: E402

KEY = "mavkin/vehicle/1/estimate/attitude"


def main() -> None:
    port, endpoint = int(sys.argv[1]), sys.argv[2]
    session = open_session(ZenohOptions(mode="client", connect=[endpoint]))
    pub = session.declare_publisher(KEY)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(1.0)
    print("ready", flush=True)
    try:
        while True:
            try:
                raw = sock.recv(65536)
            except TimeoutError:
                continue
            t_usec = raw_imu_time_usec(raw, 1)
            if t_usec is not None:
                pub.put(json.dumps({"t": t_usec * 1e-6}))
    except KeyboardInterrupt:
        pass
    finally:
        session.close()


if __name__ == "__main__":
    main()
