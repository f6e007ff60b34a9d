"""The fuzzing ledger reads libFuzzer's logs and sums runs per target."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from graspd.fuzz_ledger import main, parse_log, totals

FINISHED = """\
INFO: Seed: 123
#2\tINITED cov: 2031 ft: 7399 corp: 850/930Kb exec/s: 0 rss: 33Mb
#8192\tpulse  cov: 2038 ft: 7457 corp: 857/938Kb lim: 1538 exec/s: 1300 rss: 34Mb
Done 35015 runs in 21 second(s)
stat::number_of_executed_units: 35015
stat::average_exec_per_sec:     1667
stat::new_units_added:          1132
stat::slowest_unit_time_sec:    0
stat::peak_rss_mb:              104
"""

CUT_OFF = """\
#2\tINITED cov: 8216 ft: 18184 corp: 806/7500Kb exec/s: 0 rss: 170Mb
#456315\tNEW    cov: 8300 ft: 18300 corp: 900/8000Kb lim: 20908 exec/s: 311 rss: 212Mb L: 9/9
"""

CRASHED = """\
#1024\tpulse  cov: 10 ft: 10 corp: 1/1b exec/s: 512 rss: 30Mb
==4242== ERROR: libFuzzer: deadly signal
artifact_prefix='artifacts/urdf/'; Test unit written to artifacts/urdf/crash-da39a3ee
"""


def test_a_finished_run_is_read_from_its_final_statistics() -> None:
    run = parse_log("sampler", FINISHED.splitlines())
    assert (run.executions, run.exec_per_s, run.peak_rss_mb) == (35015, 1667, 104)
    assert run.finished and not run.crashed


def test_a_run_cut_off_counts_its_last_status_line() -> None:
    run = parse_log("rpc_requests", CUT_OFF.splitlines())
    assert (run.executions, run.exec_per_s, run.peak_rss_mb) == (456315, 311, 212)
    assert not run.finished and not run.crashed


def test_a_crash_is_marked_and_a_log_without_statistics_refused() -> None:
    assert parse_log("urdf", CRASHED.splitlines()).crashed
    slow = "Test unit written to artifacts/sampler/slow-unit-4310c5f4"
    assert not parse_log("sampler", [*FINISHED.splitlines(), slow]).crashed
    with pytest.raises(ValueError, match="urdf: the log has no libFuzzer statistics"):
        parse_log("urdf", ["cargo build failed"])


def test_runs_add_up_per_target(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ledger = tmp_path / "executions.jsonl"
    for target, text in [("sampler", FINISHED), ("sampler", FINISHED), ("urdf", CRASHED)]:
        log = tmp_path / f"{target}.log"
        log.write_text(text)
        assert main(["record", "--target", target, "--log", str(log), "--ledger", str(ledger)]) == 0
    rows = [json.loads(line) for line in ledger.read_text().splitlines()]
    assert [r["target"] for r in rows] == ["sampler", "sampler", "urdf"]
    assert totals(rows) == {"sampler": {"executions": 70030, "runs": 2, "crashed": 0},
                            "urdf": {"executions": 1024, "runs": 1, "crashed": 1}}
    capsys.readouterr()
    assert main(["totals", "--ledger", str(ledger), "--goal", "70000"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1].split() == ["sampler", "70,030", "2", "0", "reached"]
    assert out[2].split() == ["urdf", "1,024", "1", "1", "short"]
