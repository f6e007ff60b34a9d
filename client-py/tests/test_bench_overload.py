"""The overload benchmark's row (graspd.bench_overload.summarise) on generator rows made to meet
or miss each target, and one short run end to end against a real server."""

from __future__ import annotations

from typing import Any

import pytest

from graspd.bench_overload import IK_P99_MS, REFUSAL_P99_MS, run, summarise
from graspd.process import default_binary


def _plan(*, ok: int = 300, refused: int = 340, refusal_p99: float = 4.0,
          others: dict[str, int] | None = None) -> list[dict[str, Any]]:
    errors = {"RESOURCE_EXHAUSTED": refused, **(others or {})} if refused else dict(others or {})
    return [{"rpc": "PlanGrasps", "phase": "ramp", "p99_ms": 1e3},
            {"rpc": "PlanGrasps", "phase": "steady", "offered_rps": 32.0, "duration_s": 20.0,
             "ok": ok, "p50_ms": 47.0, "errors": errors, "error_p50_ms": 2.0,
             "error_p99_ms": refusal_p99}]


def _ik(*, p99: float = 3.5, errors: dict[str, int] | None = None) -> list[dict[str, Any]]:
    return [{"rpc": "SolveIK", "phase": "steady", "offered_rps": 500.0, "p50_ms": 1.2,
             "p99_ms": p99, "p999_ms": 5.0, "errors": errors or {}}]


def test_a_run_within_both_targets_is_met() -> None:
    row = summarise("idle", 1, _plan(), _ik())
    assert row["met"]
    assert row["plan_refused"] == 340
    assert row["plan_served_rps"] == 15.0
    assert row["refusal_p99_ms"] == 4.0
    assert row["ik_p99_ms"] == 3.5
    assert row["plan_other_errors"] == {}


@pytest.mark.parametrize(("plan", "ik"), [
    (_plan(), _ik(p99=IK_P99_MS + 0.1)),
    (_plan(refusal_p99=REFUSAL_P99_MS + 0.1), _ik()),
    (_plan(others={"DEADLINE_EXCEEDED": 1}), _ik()),
    (_plan(), _ik(errors={"UNAVAILABLE": 1})),
])
def test_a_slow_light_call_a_slow_refusal_or_a_failed_call_misses(
        plan: list[dict[str, Any]], ik: list[dict[str, Any]]) -> None:
    assert not summarise("normal", 1, plan, ik)["met"]


def test_nothing_refused_has_no_refusal_latency() -> None:
    row = summarise("idle", 2, _plan(refused=0, refusal_p99=99.0), _ik())
    assert row["plan_refused"] == 0
    assert row["refusal_p99_ms"] is None
    assert row["met"]


def test_a_missing_row_is_an_error() -> None:
    with pytest.raises(ValueError, match="steady SolveIK"):
        summarise("idle", 1, _plan(), [])


def test_a_short_overload_run_end_to_end() -> None:
    binary = default_binary()
    if not binary.exists():
        pytest.skip(f"{binary} not built")
    row = run("idle", 1, binary=binary, plan_rate=8.0, ik_rate=100.0, seconds=2.0)
    assert row["heavy_priority"] == "idle"
    assert row["plan_offered_rps"] == 8.0
    assert row["plan_served_rps"] > 0
    assert row["ik_errors"] == {}, row
    assert row["ik_p99_ms"] is not None and row["ik_p99_ms"] > 0
