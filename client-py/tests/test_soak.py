"""The soak's checks (graspd.soak.summarise) on rows made to pass or fail each one, and a short
faults soak end to end: malformed, oversized and disconnecting calls beside valid ones, through
the real graspd-load against a real server."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from graspd.process import default_binary
from graspd.soak import MODES, run, summarise


def _row(rpc: str, step: int, *, ok: int = 100, errors: dict[str, int] | None = None,
         p99: float = 2.0, rss: float = 200.0, rss_end: float | None = None
         ) -> dict[str, Any]:
    errors = errors or {}
    return {"rpc": rpc, "phase": "steady", "step": step, "mix": "ik=1", "offered_rps": 100.0,
            "calls": ok + sum(errors.values()), "ok": ok, "errors": errors, "p99_ms": p99,
            "rss_mb_min": rss, "rss_mb_end": rss if rss_end is None else rss_end,
            "rss_mb_max": max(rss, rss_end or rss)}


def _steady(overrides: dict[int, dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """Five one-minute SolveIK rows; ``overrides`` changes some steps' fields."""
    return [_row("SolveIK", step, **(overrides or {}).get(step, {})) for step in range(1, 6)]


def test_a_quiet_steady_soak_passes() -> None:
    summary = summarise(_steady(), "", "steady")
    assert summary["passed"], summary["failures"]
    assert summary["minutes"] == 5
    assert summary["rss_growth"] == 0.0
    assert summary["p99_drift"] == {"SolveIK": 0.0}


def test_memory_growth_after_warm_up_fails() -> None:
    # The warm-up minute may grow; later minutes' lowest readings may not be more than 5 % over
    # the lowest of the minute after it.
    ok = summarise(_steady({1: {"rss": 150.0}, 2: {"rss": 200.0}, 5: {"rss": 209.0}}), "",
                   "steady")
    grown = summarise(_steady({1: {"rss": 150.0}, 2: {"rss": 200.0}, 4: {"rss": 212.0}}), "",
                      "steady")
    assert ok["passed"], ok["failures"]
    assert not grown["passed"]
    assert any("resident memory grew 6.0 %" in f for f in grown["failures"])
    assert grown["rss_floor_mb_by_minute"] == [150.0, 200.0, 200.0, 212.0, 200.0]


def test_a_large_request_in_flight_at_a_minutes_end_is_not_growth() -> None:
    # The end reading caught 60 MB in flight; the minute's lowest reading did not grow.
    summary = summarise(_steady({5: {"rss": 201.0, "rss_end": 260.0}}), "", "steady")
    assert summary["passed"], summary["failures"]
    assert summary["rss_mb_by_minute"][-1] == 260.0
    assert summary["rss_peak_mb_by_minute"][-1] == 260.0
    assert summary["rss_growth"] == 0.005


def test_p99_drift_is_first_minute_after_warm_up_to_last() -> None:
    drifted = summarise(_steady({1: {"p99": 9.0}, 2: {"p99": 2.0}, 5: {"p99": 2.5}}),
                        "", "steady")
    assert drifted["p99_drift"] == {"SolveIK": 0.25}
    assert not drifted["passed"]
    warm = summarise(_steady({1: {"p99": 9.0}, 5: {"p99": 2.2}}), "", "steady")
    assert warm["passed"], warm["failures"]


def test_any_error_fails_a_steady_soak() -> None:
    summary = summarise(_steady({3: {"errors": {"RESOURCE_EXHAUSTED": 1}}}), "", "steady")
    assert not summary["passed"]
    assert summary["kinds"]["SolveIK"]["errors"] == {"RESOURCE_EXHAUSTED": 1}


def test_faults_soak_rules() -> None:
    def rows(invalid: dict[str, Any], plan_errors: dict[str, int]) -> list[dict[str, Any]]:
        out = []
        for step in range(1, 4):
            out.append(_row("SolveIK", step))
            out.append(_row("PlanGrasps", step, ok=5, errors=plan_errors))
            out.append(_row("invalid", step, **invalid))
            out.append(_row("oversized", step, ok=0, errors={"RESOURCE_EXHAUSTED": 3}))
        return out

    refused = {"ok": 0, "errors": {"INVALID_ARGUMENT": 9, "NOT_FOUND": 2}}
    # Overload refusals of valid calls are allowed under faults; INTERNAL never is.
    fine = summarise(rows(refused, {"RESOURCE_EXHAUSTED": 2}), "", "faults")
    assert fine["passed"], fine["failures"]
    internal = summarise(rows(refused, {"INTERNAL": 1}), "", "faults")
    assert any("INTERNAL" in f for f in internal["failures"])
    accepted = summarise(rows({"ok": 1, "errors": {"INVALID_ARGUMENT": 9}}, {}), "", "faults")
    assert any("invalid: 3 calls were answered OK" in f for f in accepted["failures"])
    wrong = summarise(rows({"ok": 0, "errors": {"FAILED_PRECONDITION": 1}}, {}), "", "faults")
    assert any("FAILED_PRECONDITION" in f for f in wrong["failures"])
    panicked = summarise(rows(refused, {}), "thread 'x' panicked at src/a.rs:1:1", "faults")
    assert panicked["panics"] == 1 and not panicked["passed"]


def test_a_short_faults_soak_end_to_end(tmp_path: Path) -> None:
    binary = default_binary()
    if not (binary.parent / "graspd-load").exists():
        pytest.skip(f"no graspd-load beside {binary}")
    summary = run("faults", minutes=3, rate=150.0, mix=MODES["faults"]["mix"], binary=binary,
                  log_path=tmp_path / "server.log", step_seconds=3.0)
    # Memory is judged over minutes (make soak); 3-second steps are still warming up.
    assert summary["rss_growth"] is not None
    wrong = [f for f in summary["failures"] if not f.startswith("resident memory grew")]
    assert not wrong, wrong
    kinds = summary["kinds"]
    assert kinds["invalid"]["calls"] > 0 and kinds["invalid"]["ok"] == 0
    assert {"INVALID_ARGUMENT", "NOT_FOUND"} <= set(kinds["invalid"]["errors"])
    assert kinds["SolveIK"]["ok"] > 0 and kinds["StepPolicy"]["ok"] > 0
    assert summary["panics"] == 0
