"""Publishing the hub's updates on zenoh.

The hub callback only appends to a bounded queue (the oldest entry is dropped,
and counted, when zenoh cannot keep up); a thread of the outlet's own encodes
and puts. So a zenoh network that is slow or gone never slows ingestion. The
high-rate keys (estimate, autopilot, onboard DCM, error, truth) are best effort
with congestion control DROP; the rest (alerts, events, status, GPS, position) are
reliable and BLOCK, which only ever blocks this thread.

Also: a queryable ``{prefix}/vehicle/{sysid}/state`` that answers with the
latest of everything, a liveliness token ``{prefix}/vehicle/{sysid}/alive``
held while the vehicle's link is up, and the actions' queryable
``{prefix}/vehicle/{sysid}/action/{name}?token=T``. An action acts only with the token
this node's HTTP API takes (``--token``, compared in constant time); a node without one
refuses every action from zenoh, which reaches beyond this machine where HTTP without a
token does not. Refusals are counted (``actions_refused`` by cause). An action runs on
the event loop and is answered from there: zenoh's thread only checks and queues it, and
at most ``ACTIONS_IN_FLIGHT`` wait at once (more are refused, 429).
"""

from __future__ import annotations

import asyncio
import hmac
import logging
import threading
import time
from collections import Counter, deque
from collections.abc import Awaitable, Callable
from typing import Any

from mavkin.outlets.zenoh.keys import HIGH_RATE, SUFFIX, vehicle_key
from mavkin.vehicle.updates import Update, to_json

log = logging.getLogger("mavkin.zenoh")

QUEUE_MAX = 8192  # updates waiting for the publishing thread
ACTIONS_IN_FLIGHT = 8  # action queries queued to the loop at once; more are refused

# ``await actions(sysid, name, params)`` -> what was done, in words (raises ActionError)
ActionRunner = Callable[[int, str, dict], Awaitable[str]]


class ZenohPublisher:
    """A hub subscriber (``hub.subscribe(publisher)``); ``close()`` at exit."""

    def __init__(
        self,
        session,
        prefix: str = "mavkin",
        queue_max: int = QUEUE_MAX,
        actions: ActionRunner | None = None,
        loop: asyncio.AbstractEventLoop | None = None,
        token: str | None = None,
    ) -> None:
        """``token``: the credential an action query must carry (``?token=T``); None
        refuses them all."""
        import zenoh

        self._token = token
        self.actions_refused: Counter = Counter()
        self._in_flight = 0
        self._flight_lock = threading.Lock()
        self._z = zenoh
        self.session = session
        self.prefix = prefix
        self._queue: deque[tuple[int, Update]] = deque()
        self._queue_max = queue_max
        self.dropped = 0
        self.published: Counter = Counter()
        self.errors: Counter = Counter()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._publishers: dict[tuple[int, str], Any] = {}
        self._tokens: dict[int, Any] = {}
        self._latest: dict[int, dict[str, Any]] = {}
        self._lock = threading.Lock()  # _latest between this thread and the queryable's
        self._queryable = session.declare_queryable(f"{prefix}/vehicle/*/state", self._on_query)
        self._actions, self._loop = actions, loop
        self._action_q = None
        if actions is not None and loop is not None:
            self._action_q = session.declare_queryable(
                f"{prefix}/vehicle/*/action/*", self._on_action
            )
        self._thread = threading.Thread(target=self._run, name="mavkin-zenoh", daemon=True)
        self._thread.start()

    # ------------------------------------------------------- the hub's side

    def __call__(self, sysid: int, update: Update) -> None:
        q = self._queue
        if len(q) >= self._queue_max:
            q.popleft()
            self.dropped += 1
        q.append((sysid, update))
        # the thread drains the queue until it is empty, so only the first entry of a
        # batch needs to wake it (appended first, then counted: no entry waits unseen)
        if len(q) == 1:
            self._wake.set()

    # ----------------------------------------------------- the thread's side

    def _run(self) -> None:
        q = self._queue
        while not self._stop.is_set():
            self._wake.wait(0.5)
            self._wake.clear()
            while q:
                sysid, update = q.popleft()
                try:
                    self._publish(sysid, update)
                except Exception as exc:  # zenoh errors must never end the outlet
                    self.errors[type(exc).__name__] += 1
                    log.debug("zenoh put failed: %s", exc)

    def _publisher(self, sysid: int, kind: str):
        key = (sysid, SUFFIX[kind])
        pub = self._publishers.get(key)
        if pub is None:
            z = self._z
            fast = kind in HIGH_RATE
            pub = self._publishers[key] = self.session.declare_publisher(
                vehicle_key(self.prefix, sysid, key[1]),
                encoding=z.Encoding.APPLICATION_JSON,
                congestion_control=z.CongestionControl.DROP if fast else z.CongestionControl.BLOCK,
                reliability=z.Reliability.BEST_EFFORT if fast else z.Reliability.RELIABLE,
                priority=z.Priority.DATA if fast else z.Priority.INTERACTIVE_HIGH,
            )
        return pub

    def _publish(self, sysid: int, update: Update) -> None:
        kind = update.kind
        payload = update.payload()  # the web store's dict too: built once
        if sysid not in self._tokens and (kind != "link" or payload.get("state") == "up"):
            self._set_alive(sysid, True)
        if kind == "link":
            self._set_alive(sysid, payload.get("state") == "up")
        self._publisher(sysid, kind).put(to_json(payload))
        self.published[kind] += 1
        with self._lock:
            latest = self._latest.setdefault(sysid, {})
            if kind == "alert":
                active = latest.setdefault("alerts_active", {})
                if payload.get("state") == "start":
                    active[payload.get("axis", "?")] = payload
                else:
                    active.pop(payload.get("axis", "?"), None)
            elif SUFFIX[kind] != "event":
                latest[kind] = payload
        if kind == "forgotten":  # no longer followed: its token, publishers and latest go
            self._forget(sysid)

    def _forget(self, sysid: int) -> None:
        tok = self._tokens.pop(sysid, None)
        if tok is not None:
            tok.undeclare()
        for key in [k for k in self._publishers if k[0] == sysid]:
            self._publishers.pop(key).undeclare()
        with self._lock:
            self._latest.pop(sysid, None)

    def _set_alive(self, sysid: int, alive: bool) -> None:
        tok = self._tokens.get(sysid)
        if alive and tok is None:
            self._tokens[sysid] = self.session.liveliness().declare_token(
                vehicle_key(self.prefix, sysid, "alive")
            )
        elif not alive and tok is not None:
            tok.undeclare()
            self._tokens[sysid] = None  # known, link down (not re-declared by data)

    # -------------------------------------------------------- the queryable

    def state(self, sysid: int) -> dict[str, Any]:
        with self._lock:
            latest = dict(self._latest.get(sysid, {}))
            active = dict(latest.pop("alerts_active", {}))
        return {
            "sysid": sysid,
            "online": self._tokens.get(sysid) is not None,
            "t_host": time.time(),
            **latest,
            "alerts_active": list(active.values()),
        }

    def _on_query(self, query) -> None:
        z = self._z
        asked = query.key_expr
        with self._lock:
            sysids = sorted(self._latest)
        for sysid in sysids:
            key = vehicle_key(self.prefix, sysid, "state")
            if z.KeyExpr(key).intersects(asked):
                try:
                    query.reply(
                        key, to_json(self.state(sysid)), encoding=z.Encoding.APPLICATION_JSON
                    )
                except Exception as exc:
                    self.errors[type(exc).__name__] += 1

    def _on_action(self, query) -> None:
        """``{prefix}/vehicle/{sysid}/action/{realign|gps-outage}?token=T[;seconds=S]``:
        checked here, run on the event loop (where the pipelines live) and answered from
        there with what was done; zenoh's thread never waits for it."""
        key = str(query.key_expr)
        try:
            sysid, name = int(key.split("/")[-3]), key.split("/")[-1]
        except (ValueError, IndexError):
            return  # not a key of ours
        with self._lock:
            ours = sysid in self._latest
        if not ours:
            return  # another node's vehicle: it answers, this one stays silent
        params = dict(query.parameters) if query.parameters else {}
        given = params.pop("token", None)
        if self._token is None:
            return self._refuse(query, "no token", 401,
                                "this node has no --token: actions over zenoh need one (give "
                                "the same token to this node and to the dashboard)")  # fmt: skip
        if given is None or not hmac.compare_digest(given.encode(), self._token.encode()):
            cause = "no token given" if given is None else "wrong token"
            return self._refuse(query, cause, 401, f"{cause}: add ?token=TOKEN to the selector")
        with self._flight_lock:
            if self._in_flight >= ACTIONS_IN_FLIGHT:
                busy = True
            else:
                busy = False
                self._in_flight += 1
        if busy:
            return self._refuse(query, "busy", 429, "too many actions in flight: try again")
        try:
            fut = asyncio.run_coroutine_threadsafe(self._actions(sysid, name, params), self._loop)
        except Exception as exc:
            self._done()
            return self._reply_error(query, exc)
        fut.add_done_callback(lambda f: self._answer(query, key, sysid, name, f))

    def _answer(self, query, key: str, sysid: int, name: str, fut) -> None:
        z = self._z
        try:
            detail = fut.result()
            query.reply(key, to_json({"sysid": sysid, "action": name, "detail": detail}),
                        encoding=z.Encoding.APPLICATION_JSON)  # fmt: skip
        except Exception as exc:  # the asker gets the reason; we keep serving
            self._reply_error(query, exc)
        finally:
            self._done(query)

    def _done(self, query=None) -> None:
        with self._flight_lock:
            self._in_flight -= 1
        if query is not None:
            query.drop()  # the reply is final: the asker's get() ends now

    def _refuse(self, query, cause: str, status: int, detail: str) -> None:
        self.actions_refused[cause] += 1
        query.reply_err(to_json({"status": status, "detail": detail}))

    def _reply_error(self, query, exc: Exception) -> None:
        status = getattr(exc, "status", 400)
        try:
            query.reply_err(to_json({"status": status, "detail": str(exc) or type(exc).__name__}))
        except Exception as err:
            self.errors[type(err).__name__] += 1

    # -------------------------------------------------------------- the end

    def flush(self, timeout: float = 2.0) -> bool:
        """Wait until the queue is empty (True) or ``timeout`` passes."""
        deadline = time.monotonic() + timeout
        while self._queue and time.monotonic() < deadline:
            self._wake.set()
            time.sleep(0.005)
        return not self._queue

    def close(self) -> None:
        self.flush(1.0)
        self._stop.set()
        self._wake.set()
        self._thread.join(2.0)
        for tok in self._tokens.values():
            if tok is not None:
                tok.undeclare()
        self._tokens.clear()
        self._queryable.undeclare()
        if self._action_q is not None:
            self._action_q.undeclare()
        for pub in self._publishers.values():
            pub.undeclare()
        self._publishers.clear()

    def stats(self) -> dict[str, Any]:
        return {
            "published": dict(self.published),
            "queued": len(self._queue),
            "dropped": self.dropped,
            "errors": dict(self.errors),
            "actions_refused": dict(self.actions_refused),
        }
