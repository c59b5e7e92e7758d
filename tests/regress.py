"""Map-quality regression over the sample logs (``make regress``, ``make regress-update``).

Every simulated sample log (``samples/<world>.csv``, made from
``samples/worlds/<world>.yaml``) is fused with every shipped config and scored
against its world's ground truth; the scores are compared with
``samples/baseline.json``.  A metric is a regression when it is worse than its
baseline by more than its tolerance below; better is fine (``--update`` then
records it).  Runs are deterministic on one machine; the tolerances allow for
other machines and library versions, where a float rounding a hair differently
can move a cell across a threshold.  A leak-free map must stay leak-free: where
the baseline has no leaks, the tolerance is zero.  Besides, the default config
must hold the floors of :data:`FLOORS` on every world whatever the baseline
says (issue #4: no leaks, at most 1 % of the empty cells behind walls).

Usage: python tests/regress.py [--update] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from click.testing import CliRunner

from sonarmap.cli import main as sonarmap_cli
from sonarmap.score import HIGHER_IS_BETTER, METRICS

ROOT = Path(__file__).resolve().parents[1]
BASELINE = ROOT / "samples" / "baseline.json"
WORLDS = ("specular_room", "laboratory", "corridor", "office")
CONFIGS = ("default", "quadratic", "exponential", "addition")
TOLERANCE = {  # how much worse than the baseline a metric may get
    "occupied_precision": 0.02, "occupied_recall": 0.02, "free_coverage": 0.02,
    "false_free_rate": 0.01, "emptiness_behind_walls": 0.01, "leaks": 10,
    "wall_placement_error_m": 0.02, "cross_entropy_bits": 0.05,
}


FLOORS = {  # issue #4's floors for the default config on every world, held absolutely
    "leaks": 0, "emptiness_behind_walls": 0.01,  # at most
}
"""Only the floors that hold: occupied recall and free coverage of at least 0.95 do not
(0.60-0.86 and 0.62-0.84 on the shipped worlds, line of sight; 0.84-0.95 and 0.65-0.86 over
sonar-observable cells; ``make diagnose-floors`` says why), so they are not here: the baseline
holds them where they are."""


def run(*args: str) -> str:
    """Run a sonarmap command in-process; its stdout, or SystemExit with its message."""
    result = CliRunner().invoke(sonarmap_cli, list(args))
    if result.exit_code != 0:
        raise SystemExit(f"sonarmap {' '.join(args)} failed:\n{result.output}")
    return result.stdout


def measure(work: Path) -> dict[str, dict[str, float | int | None]]:
    """Scores of every world × config, keyed "world/config"."""
    scores = {}
    for world in WORLDS:
        truth = work / world / "truth"
        (work / world).mkdir(parents=True, exist_ok=True)
        run("simulate", str(ROOT / "samples" / "worlds" / f"{world}.yaml"),
            "--out", str(work / world / "log.csv"), "--truth", str(truth), "--overwrite")
        for config in CONFIGS:
            out = work / world / config
            run("fuse", str(ROOT / "samples" / f"{world}.csv"), "--out", str(out), "--overwrite",
                "--quiet", "--config", str(ROOT / "configs" / f"{config}.yaml"))
            run("score", str(out), "--truth", str(truth))
            scores[f"{world}/{config}"] = json.loads((out / "score.json").read_text())["metrics"]
    return scores


def regressions(baseline: dict[str, dict], now: dict[str, dict]) -> list[str]:
    """One line per metric worse than its baseline beyond tolerance (or a missing run)."""
    problems = []
    for run_name, expected in sorted(baseline.items()):
        got = now.get(run_name)
        if got is None:
            problems.append(f"{run_name}: not measured")
            continue
        for metric in METRICS:
            was, is_ = expected.get(metric), got.get(metric)
            if was is None or is_ is None:
                if was != is_:
                    problems.append(f"{run_name} {metric}: baseline {was}, now {is_}")
                continue
            worse = (was - is_) if metric in HIGHER_IS_BETTER else (is_ - was)
            allowed = 0 if metric == "leaks" and was == 0 else TOLERANCE[metric]
            if worse > allowed:
                problems.append(f"{run_name:<28} {metric:<24} baseline {was:>9.4f}  now {is_:>9.4f}"
                                f"  worse by {worse:.4f} (tolerance {allowed})")
    problems += [f"{name}: not in the baseline (make regress-update)" for name in sorted(now)
                 if name not in baseline]
    return problems + below_floors(now)


def below_floors(now: dict[str, dict]) -> list[str]:
    """One line per default-config metric beyond its floor in :data:`FLOORS`."""
    problems = []
    for run_name, got in sorted(now.items()):
        if not run_name.endswith("/default"):
            continue
        for metric, limit in FLOORS.items():
            value = got.get(metric)
            if value is not None and value > limit:
                problems.append(f"{run_name:<28} {metric:<24} {value} beyond its floor (at most "
                                f"{limit})")
    return problems


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--update", action="store_true", help="rewrite samples/baseline.json")
    parser.add_argument("--out", type=Path, help="keep the maps here (default: a temporary dir)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as temporary:
        now = measure(args.out or Path(temporary))
    if args.update:
        BASELINE.write_text(json.dumps(now, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        print(f"wrote {BASELINE} ({len(now)} runs)")
        return 0
    problems = regressions(json.loads(BASELINE.read_text(encoding="utf-8")), now)
    for line in problems:
        print(line)
    print(f"{len(now)} runs, {len(problems)} regressions against {BASELINE.name}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
