"""Schemathesis against the live server: no request the fuzzer makes, within the spec or outside it, gets a 500."""

from __future__ import annotations

import schemathesis
from hypothesis import HealthCheck, Phase, given, settings
from live_platform import AUTH

schemathesis.serializer.alias("video/webm", "application/octet-stream")  # the reference clip's upload body

EXAMPLES = 6
"""Generated requests per operation (and the spec's own examples): with a fixed seed, the same few hundred
requests every run, which reach each parameter's edges (huge ids and seeds, empty strings, wrong types)."""


def test_no_request_makes_the_live_server_fail(platform):
    r = platform.http.post("/api/v1/experiments", json={"preset": "tiny", "max_queries": 10}, headers=AUTH)
    assert r.status_code == 201, r.text
    schema = schemathesis.openapi.from_url(f"{platform.http.base_url}/openapi.json")
    failures, operations = [], 0
    for result in schema.get_all_operations():
        operation = result.ok()
        operations += 1

        @given(case=operation.as_strategy())
        @settings(
            max_examples=EXAMPLES,
            deadline=None,
            phases=[Phase.explicit, Phase.generate],
            suppress_health_check=list(HealthCheck),
            database=None,
            derandomize=True,
        )
        def no_server_error(case: schemathesis.Case) -> None:
            response = case.call(headers=AUTH, timeout=30)
            assert response.status_code < 500, f"{case.method} {case.formatted_path}: {response.status_code}"

        try:
            no_server_error()
        except AssertionError as err:
            failures.append(str(err).splitlines()[0])
    assert operations >= 20 and failures == []
