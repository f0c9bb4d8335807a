"""Zenoh peers for the tests, all on loopback: a router in this process, clients of it,
a collector of samples, and mavkin's ingest node connected to the router."""

import json
import threading

from .conftest import require
from .live import Mavkin, free_port

zenoh = require("zenoh")


def zenoh_config(mode, listen=(), connect=()):
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("scouting/multicast/enabled", "false")  # tests never announce themselves
    if listen:
        c.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        c.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return c


class Router:
    def __init__(self):
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.session = zenoh.open(zenoh_config("router", listen=[self.endpoint]))

    def restart(self):
        self.session.close()

    def client(self):
        return zenoh.open(zenoh_config("client", connect=[self.endpoint]))


class Collector:
    """Every sample under a key expression, with its key, JSON value and encoding."""

    def __init__(self, session, keyexpr="mavkin/**"):
        self.samples = []
        self.lock = threading.Lock()
        self.sub = session.declare_subscriber(keyexpr, self._on)

    def _on(self, s):
        with self.lock:
            self.samples.append(
                (str(s.key_expr), json.loads(s.payload.to_string()), str(s.encoding))
            )

    def by_key(self, suffix):
        with self.lock:
            return [v for k, v, _ in self.samples if k.endswith(suffix)]


def start_ingest(router, *extra, headers=None):
    return Mavkin(
        "run", "sim", "--zenoh-mode", "client", "--zenoh-connect", router.endpoint, *extra
    ).wait_up(headers=headers)
