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
    assert len(problems) == 6
    assert any("room/default" in p and "leaks" in p and "worse by 11" in p for p in problems)
    assert any("room/quadratic" in p and "leaks" in p for p in problems)
    assert problems[-2] == "room/new: not in the baseline (make regress-update)"
    assert problems[-1].startswith("room/default") and "beyond its floor" in problems[-1]
    assert regress.regressions(baseline, {}) == ["room/default: not measured",
                                                  "room/quadratic: not measured"]


def test_the_default_config_is_held_to_its_floors_whatever_the_baseline() -> None:
    clean = {"room/default": {"leaks": 0, "emptiness_behind_walls": 0.01},
             "room/quadratic": {"leaks": 500, "emptiness_behind_walls": 0.4}}
    assert regress.below_floors(clean) == []
    leaking = {"room/default": {"leaks": 3, "emptiness_behind_walls": 0.011}}
    problems = regress.below_floors(leaking)
    assert len(problems) == 2 and all(p.startswith("room/default") for p in problems)
    assert regress.regressions(leaking, leaking) == problems  # a baseline that leaks too
