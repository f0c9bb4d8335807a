"""A zenoh router from zenoh-python, for where the eclipse/zenoh image cannot be pulled.

``python /opt/zenoh-router.py ENDPOINT [CONFIG.json5]`` listens on ENDPOINT (default
``tcp/0.0.0.0:7447``) with multicast scouting off, as the compose file's zenoh service
does, and runs until SIGTERM or SIGINT. The compose test (docker/compose.ci.yml) uses it
in mavkin's own image: it routes the same protocol as zenohd, though it is not zenohd
(no REST plugin, no storage).
"""

import json
import signal
import sys
import threading

import zenoh


def main() -> int:
    endpoint = sys.argv[1] if len(sys.argv) > 1 else "tcp/0.0.0.0:7447"
    config = zenoh.Config.from_file(sys.argv[2]) if len(sys.argv) > 2 else zenoh.Config()
    config.insert_json5("mode", json.dumps("router"))
    config.insert_json5("listen/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    session = zenoh.open(config)
    print(f"zenoh router on {endpoint}", flush=True)
    stop.wait()
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
