"""The batch-size benchmark on the shipped grasp model, a few sizes."""

from __future__ import annotations

import json

import pytest

from graspd.bench_shapes import main


def test_reports_both_rounds_over_the_sizes_asked(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--sizes", "3", "--first", "5"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["model"] == "grasp_quality"
    assert (row["sizes"], row["rows"]) == (3, [5, 7])
    assert row["new_sizes_pass_p50_ms"] > 0 and row["seen_sizes_pass_p50_ms"] > 0
    assert row["rss_anon_mb_after_new"] > 0 and row["rss_anon_mb_before"] > 0
