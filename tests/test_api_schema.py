"""The HTTP API from outside: schemathesis generates requests from our own OpenAPI schema
(valid and invalid parameters, extreme values) against a real service, and checks every
answer: never a 500, only documented status codes, bodies in their documented shape."""

from __future__ import annotations

import pytest

from .conftest import require
from .live import Mavkin

schemathesis = require("schemathesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from schemathesis.specs.openapi.checks import positive_data_acceptance  # noqa: E402

EXAMPLES = 25  # per operation


@pytest.fixture(scope="module")
def service():
    with Mavkin("run", "sim", "--no-zenoh") as m:
        m.wait_up()
        yield m


def _check(op, base_url: str) -> int:
    """Run schemathesis' cases of one operation; returns how many ran, raises on a failure."""
    # export's end >= start is a rule between two parameters, which OpenAPI cannot say:
    # a 422 for end before start is right, not a schema-valid request refused
    excluded = [positive_data_acceptance] if op.path.endswith("/export") else []
    ran = 0

    @given(case=op.as_strategy())
    @settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))  # fmt: skip
    def check(case):
        nonlocal ran
        ran += 1
        case.call_and_validate(base_url=base_url, excluded_checks=excluded)

    check()
    return ran


def test_every_operation_answers_as_its_schema_says(service):
    schema = schemathesis.openapi.from_url(service.url + "/openapi.json")
    operations = [r.ok() for r in schema.get_all_operations()]
    # health, vehicles, forgotten, state, history, metrics, messages, export, 2 actions,
    # the replay's state and its command (409 here: the simulator is not a replay)
    assert len(operations) == 12
    failures, cases = [], 0
    for op in operations:
        try:
            cases += _check(op, service.url)
        except BaseException as exc:  # schemathesis raises an exception group of failures
            if isinstance(exc, KeyboardInterrupt):
                raise
            failures.append(f"{op.label}: {exc}")
    assert not failures, "\n\n".join(failures)
    assert cases > 5 * len(operations)
    assert service.proc.poll() is None  # and the service is still up
