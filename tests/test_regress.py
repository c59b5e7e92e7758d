"""Map quality guarded in CI: the sample logs score no worse than samples/baseline.json."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import regress  # noqa: E402


def test_no_sample_map_got_worse(tmp_path: Path) -> None:
    baseline = json.loads(regress.BASELINE.read_text())
    now = regress.measure(tmp_path)
    assert set(now) == set(baseline)
    assert regress.regressions(baseline, now) == []


def test_a_worse_metric_beyond_tolerance_is_reported_and_a_better_one_is_not() -> None:
    baseline = {"room/default": {"leaks": 0, "occupied_recall": 0.9, "free_coverage": None},
                "room/quadratic": {"leaks": 100}}
    within = {"room/default": {"leaks": 0, "occupied_recall": 0.885, "free_coverage": None},
              "room/quadratic": {"leaks": 110}}
    assert regress.regressions(baseline, within) == []
    leaking = {**within, "room/default": {**within["room/default"], "leaks": 1}}
    assert regress.regressions(baseline, leaking)[0].startswith("room/default")  # 0 stays 0
    better = {**within, "room/default": {"leaks": 0, "occupied_recall": 0.99,
                                         "free_coverage": None}}
    assert regress.regressions(baseline, better) == []
    worse = {"room/default": {"leaks": 11, "occupied_recall": 0.87, "free_coverage": 0.5},
             "room/quadratic": {"leaks": 111}, "room/new": {}}
    problems = regress.regressions(baseline, worse)
    assert len(problems) == 5
    assert any("room/default" in p and "leaks" in p and "worse by 11" in p for p in problems)
    assert any("room/quadratic" in p and "leaks" in p for p in problems)
    assert problems[-1] == "room/new: not in the baseline (make regress-update)"
    assert regress.regressions(baseline, {}) == ["room/default: not measured",
                                                  "room/quadratic: not measured"]
