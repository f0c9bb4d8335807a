"""Vehicles from a zenoh network into a :class:`~mavkin.view.store.VehicleStore`
(``mavkin run zenoh``): one dashboard for every vehicle of every ingest node.

Samples arrive on zenoh's threads; they are parsed there and handed to the
event loop through a bounded queue (the oldest dropped, and counted, if the
loop falls behind), where the store is updated. A vehicle whose liveliness
token goes is marked offline. At start the ``state`` queryables of the ingest
nodes give the full picture at once.
"""

from __future__ import annotations

import asyncio
import json
import logging
from collections import deque
from typing import Any

from mavkin.counting import BoundedCounter
from mavkin.outlets.zenoh.keys import KIND_OF, parse_vehicle_key
from mavkin.outlets.zenoh.validate import payload_problem
from mavkin.vehicle.updates import STATE_KINDS
from mavkin.view.store import VehicleStore

log = logging.getLogger("mavkin.zenoh")

QUEUE_MAX = 8192


class ZenohVehicles:
    def __init__(
        self, session, store: VehicleStore, loop: asyncio.AbstractEventLoop, prefix: str = "mavkin"
    ) -> None:
        self.session = session
        self.store = store
        self.prefix = prefix
        self.loop = loop
        self.received = 0
        self.bad = 0  # samples that were not JSON objects, or not the update they claim
        self.bad_causes = BoundedCounter()
        self.dropped = 0
        self._pending: deque[tuple[int, dict[str, Any] | bool]] = deque()
        self._scheduled = False
        self._sub = session.declare_subscriber(f"{prefix}/vehicle/*/**", self._on_sample)
        self._alive = session.liveliness().declare_subscriber(
            f"{prefix}/vehicle/*/alive", self._on_alive, history=True
        )

    # ------------------------------------------------------ zenoh's threads

    def _on_sample(self, sample) -> None:
        parsed = parse_vehicle_key(self.prefix, str(sample.key_expr))
        if parsed is None:
            return
        sysid, suffix = parsed
        try:
            payload = json.loads(sample.payload.to_string())
        except (ValueError, UnicodeDecodeError):
            self.bad += 1
            return
        if not isinstance(payload, dict):
            self.bad += 1
            return
        if suffix in KIND_OF and "kind" not in payload:
            payload["kind"] = KIND_OF[suffix]
        problem = payload_problem(payload)
        if problem is not None:  # never stored: a forged sample must not break the API
            self.bad += 1
            self.bad_causes.add(problem)
            return
        self._hand_over(sysid, payload)

    def _on_alive(self, sample) -> None:
        import zenoh

        parsed = parse_vehicle_key(self.prefix, str(sample.key_expr))
        if parsed is not None:
            self._hand_over(parsed[0], sample.kind == zenoh.SampleKind.PUT)

    def _hand_over(self, sysid: int, item) -> None:
        self.received += 1
        q = self._pending
        if len(q) >= QUEUE_MAX:
            q.popleft()
            self.dropped += 1
        q.append((sysid, item))
        if not self._scheduled:
            self._scheduled = True
            try:
                self.loop.call_soon_threadsafe(self._drain)
            except RuntimeError:  # the loop is closed: we are shutting down
                pass

    # ----------------------------------------------------------- the loop

    def _drain(self) -> None:
        self._scheduled = False
        q = self._pending
        store = self.store
        while q:
            sysid, item = q.popleft()
            if isinstance(item, bool):
                store.set_online(sysid, item)
            else:
                store.apply(sysid, item)

    async def fetch_state(self, timeout: float = 2.0) -> int:
        """Ask every ingest node for the latest of everything; returns vehicles answered."""

        def get() -> list[tuple[int, dict]]:
            out = []
            for reply in self.session.get(f"{self.prefix}/vehicle/*/state", timeout=timeout):
                if reply.ok is None:
                    continue
                parsed = parse_vehicle_key(self.prefix, str(reply.ok.key_expr))
                try:
                    state = json.loads(reply.ok.payload.to_string())
                except ValueError:
                    continue
                if parsed is not None and isinstance(state, dict):
                    out.append((parsed[0], state))
            return out

        answers = await asyncio.to_thread(get)
        for sysid, state in answers:
            parts = [{**state[k], "kind": k} for k in STATE_KINDS if isinstance(state.get(k), dict)]
            alerts = state.get("alerts_active")
            parts += [{**a, "kind": "alert"} for a in alerts or [] if isinstance(a, dict)]
            for p in parts:
                problem = payload_problem(p)
                if problem is None:
                    self.store.apply(sysid, p)
                else:
                    self.bad += 1
                    self.bad_causes.add(problem)
            self.store.set_online(sysid, bool(state.get("online", True)))
        return len(answers)

    def close(self) -> None:
        self._sub.undeclare()
        self._alive.undeclare()

    def stats(self) -> dict[str, Any]:
        return {
            "received": self.received, "bad": self.bad, "bad_causes": dict(self.bad_causes),
            "dropped": self.dropped,
        }  # fmt: skip


class ZenohActions:
    """The dashboard's actions sent to the ingest node that holds the vehicle (its
    ``action`` queryable); implements the web outlet's ``Actions``."""

    def __init__(
        self, session, prefix: str = "mavkin", timeout: float = 5.0, token: str | None = None
    ) -> None:
        """``token``: sent with each action (the ingest node acts only with its own)."""
        self.session = session
        self.prefix = prefix
        self.timeout = timeout
        self.token = token

    async def _ask(self, sysid: int, name: str, params: str = "") -> str:
        from mavkin.outlets.web.context import ActionError

        # zenoh separates a selector's parameters with ";"
        query = ";".join(p for p in (params, f"token={self.token}" if self.token else "") if p)
        selector = f"{self.prefix}/vehicle/{sysid}/action/{name}" + (f"?{query}" if query else "")

        def get():
            return list(self.session.get(selector, timeout=self.timeout))

        replies = await asyncio.to_thread(get)
        for reply in replies:
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_string()).get("detail", "done")
            try:
                err = json.loads(reply.err.payload.to_string())
            except ValueError:
                err = {"status": 502, "detail": reply.err.payload.to_string()}
            raise ActionError(int(err.get("status", 502)), err.get("detail", "failed"))
        raise ActionError(
            504, f"no ingest node answered for vehicle {sysid} within {self.timeout:g} s"
        )

    async def realign(self, sysid: int) -> str:
        return await self._ask(sysid, "realign")

    async def gps_outage(self, sysid: int, seconds: float) -> str:
        return await self._ask(sysid, "gps-outage", f"seconds={seconds:g}")

    async def replay(self, command: str, value: float | None) -> dict:
        from mavkin.outlets.web.context import ActionError

        raise ActionError(
            409, "a viewer does not replay: the controls are on the service replaying the log"
        )
