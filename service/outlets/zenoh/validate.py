"""What a sample from zenoh must be before a viewer stores it.

Anyone who can put on mavkin's keys can send anything: ``{"t": "abc"}`` under an
estimate key, or an alert whose ``axis`` is an object, stored as it came, would make
every API answer of ``mavkin run zenoh`` a 500. A payload is checked against the update it claims to be
(:mod:`mavkin.vehicle.updates`, field by field, by the fields' declared types) and an
alert against the fields the store and the API read; what fails is dropped and counted.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any

from mavkin.vehicle import updates as u

_CLASSES = {
    c.kind: c
    for c in vars(u).values()
    if isinstance(c, type) and issubclass(c, u.Update) and c is not u.Update
}
# the alert's own fields, flattened into its payload (AlertUpdate.build_payload)
_ALERT = {"axis": str, "start_s": float, "end_s": float, "peak_deg": float, "silent_s": float,
          "count": int}  # fmt: skip
_MAX_NUMBERS = 64  # a tuple field is a few numbers: a long list is no vector of ours


def _hints(cls) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls) if not f.name.startswith("_")}


_FIELDS = {kind: _hints(cls) for kind, cls in _CLASSES.items()}


def _number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _fits(value, hint) -> bool:
    """Whether a JSON value fits a declared type (None, numbers, str, bool, tuples of
    numbers, dicts); a type this does not know passes."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_fits(value, a) for a in args)
    if hint is type(None):
        return value is None
    if hint is float:
        return _number(value)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is bool:
        return isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    if origin is tuple or hint is tuple:
        if not isinstance(value, list) or len(value) > _MAX_NUMBERS:
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_fits(v, args[0]) for v in value)
        if args:
            return len(args) == len(value) and all(map(_fits, value, args))
        return True
    if origin is dict or hint is dict:
        return isinstance(value, dict)
    return True


def payload_problem(payload: dict[str, Any]) -> str | None:
    """Why a sample's payload cannot be stored, or None."""
    kind = payload.get("kind")
    if not isinstance(kind, str):
        return "no kind"
    for name in ("t", "t_host"):
        v = payload.get(name)
        if v is not None and not _number(v):
            return f"{kind}: {name} is not a number"
    fields = _FIELDS.get(kind)
    if fields is None:
        return f"unknown kind {kind!r}"
    for name, hint in fields.items():
        if name in payload and not _fits(payload[name], hint):
            return f"{kind}: {name} is not {hint}"
    if kind == "status":  # flattened (StatusUpdate): the API's own model says what fits
        from mavkin.outlets.web.models import Status
        from pydantic import ValidationError

        try:
            Status.model_validate(payload)
        except ValidationError as exc:
            first = exc.errors()[0]
            return f"status: {'.'.join(map(str, first['loc']))} {first['msg']}"
    if kind == "alert":
        for name, typ in _ALERT.items():
            v = payload.get(name)
            if v is not None and not (_number(v) if typ is float else isinstance(v, typ)):
                return f"alert: {name} is not {typ.__name__}"
        if not isinstance(payload.get("axis"), str):
            return "alert: no axis"
    return None
