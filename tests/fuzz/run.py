"""``make fuzz``: every parser's target for its full budget, one process per parser.

Prints per parser: inputs tried, distinct error messages (numbers, quoted values
and paths normalised), the slowest input's time and the peak memory (resident
set of the parser's process, and its growth over the fuzzing).  Each input has a
time bound (SIGALRM) and the process an address-space limit, so a hang or a
runaway allocation is caught as a failure, not waited for.  Exit status 1 if
any input ended in anything but a result or a sonarmap error; the minimal
failing input is printed for a regression test.

    python tests/fuzz/run.py [--examples N] [--seed S] [--time-bound S] [TARGET ...]
"""

from __future__ import annotations

import argparse
import json
import re
import resource
import subprocess
import sys
import time
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, for `fuzz` and helpers

DEFAULT_EXAMPLES = 10_000
MEMORY_LIMIT_BYTES = 3 << 30  # an input that tries to allocate more fails with MemoryError
_NORMALISE = [(re.compile(r"/[^\s:'\"]*"), "PATH"), (re.compile(r"'[^']*'"), "'…'"),
              (re.compile(r"\"[^\"]*\""), "\"…\""), (re.compile(r"0x[0-9a-f]+"), "N"),
              (re.compile(r"[-+]?\d[\d,._]*(e[-+]?\d+)?"), "N")]


def normalise(message: str) -> str:
    """An error message with its particulars replaced, so equal kinds of errors compare equal."""
    for pattern, replacement in _NORMALISE:
        message = pattern.sub(replacement, message)
    return message


def describe_failure(err: BaseException) -> str:
    """Each distinct failure hypothesis found: where it was raised, what, and the minimal input."""
    found = list(err.exceptions) if isinstance(err, BaseExceptionGroup) else [err]
    parts = []
    for failure in found:
        frame = traceback.extract_tb(failure.__traceback__)[-1]
        notes = " ".join(getattr(failure, "__notes__", []))
        parts.append(f"{type(failure).__name__}: {str(failure)[:300]}\n    at {frame.filename}:"
                     f"{frame.lineno} ({frame.name})\n    {notes[:700]}")
    return "\n  ".join(parts)


def fuzz_one(name: str, examples: int, seed: int, time_bound_s: float) -> dict[str, object]:
    """Run target ``name`` in this process; the statistics as a dict."""
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis import seed as hypothesis_seed

    from fuzz.known import known_defect
    from fuzz.targets import TARGETS, time_limit
    from sonarmap.errors import SonarmapError

    target = TARGETS[name]
    stats: dict[str, object] = {"target": name}
    messages: set[str] = set()
    known: dict[str, int] = {}
    slowest = [0.0, 0]
    tried = [0]
    strategy = target.inputs()
    rss_before_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss

    @hypothesis_seed(seed)
    @settings(max_examples=examples, deadline=None, database=None,
              suppress_health_check=list(HealthCheck), phases=[Phase.generate, Phase.shrink])
    @given(strategy)
    def survive(data: bytes) -> None:
        tried[0] += 1
        start = time.perf_counter()
        try:
            with time_limit(time_bound_s):
                target.run(data)
        except SonarmapError as err:
            assert str(err).strip(), "an error without a message"
            messages.add(normalise(str(err)))
        except Exception as err:
            which = known_defect(name, err)
            if which is None:
                raise
            known[which] = known.get(which, 0) + 1
        finally:
            took = time.perf_counter() - start
            if took > slowest[0]:
                slowest[:] = [took, len(data)]

    try:
        survive()
        stats["failure"] = None
    except Exception as err:  # the minimal failing input, after hypothesis shrank it
        stats["failure"] = describe_failure(err)
    stats.update(inputs=tried[0], distinct_errors=len(messages), slowest_s=slowest[0],
                 slowest_bytes=slowest[1],
                 peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                 rss_growth_mb=(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss_before_kb)
                 / 1024, errors=sorted(messages), known=known)
    return stats


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("targets", nargs="*")
    parser.add_argument("--examples", type=int, default=DEFAULT_EXAMPLES)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-bound", type=float, default=10.0)
    parser.add_argument("--one", help=argparse.SUPPRESS)  # the per-parser child process
    parser.add_argument("--list-errors", action="store_true", help="print every distinct error")
    args = parser.parse_args()
    if args.one:
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT_BYTES, MEMORY_LIMIT_BYTES))
        print(json.dumps(fuzz_one(args.one, args.examples, args.seed, args.time_bound)))
        return 0
    from fuzz.targets import TARGETS

    names = args.targets or sorted(TARGETS)
    print(f"{'parser':<14}{'inputs':>8}{'distinct errors':>17}{'slowest s':>11}{'peak RSS MB':>13}"
          f"{'growth MB':>11}  result", flush=True)
    failed = False
    for name in names:
        start = time.monotonic()
        child = subprocess.run([sys.executable, __file__, "--one", name, "--examples",
                                str(args.examples), "--seed", str(args.seed), "--time-bound",
                                str(args.time_bound)], capture_output=True, text=True)
        try:
            stats = json.loads(child.stdout.strip().splitlines()[-1])
        except (IndexError, json.JSONDecodeError):
            print(f"{name:<14} the fuzzing process died (exit {child.returncode}):\n{child.stderr}")
            failed = True
            continue
        failure = stats["failure"]
        failed |= failure is not None
        print(f"{name:<14}{stats['inputs']:>8,}{stats['distinct_errors']:>17,}"
              f"{stats['slowest_s']:>11.3f}{stats['peak_rss_mb']:>13.0f}{stats['rss_growth_mb']:>11.0f}  "
              f"{'clean' if failure is None else 'FAILED'} ({time.monotonic() - start:.0f} s)",
              flush=True)
        for which, count in stats["known"].items():
            print(f"  known defect (xfail in tests/test_fuzz_regressions.py): {which}: {count} inputs")
        if failure is not None:
            print(f"  {failure}")
        if args.list_errors:
            for message in stats["errors"]:
                print(f"    {message[:160]}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
