"""Whether two ``sonarmap fuse`` output directories hold the same map (not part of ``make bench``).

    .venv/bin/python tests/bench/same_outputs.py DIR_A DIR_B

compares, and prints one line per file, exiting 1 if any differs:

- ``map.png``, ``probability.png``, ``preview.png``, ``map.pgm``, ``map.yaml``: byte for byte;
- ``grid.npz``: the same array names, each array's dtype, shape and bytes;
- ``map.mcap``: the decoded messages (topic, schema, log and publish time, data bytes) in log-time
  order and in file order, and the channels' metadata; the file's bytes are compared too and
  reported, without failing, as "decoded equal" when only they differ;
- ``summary.json``: equal but for the timings (``kernel_seconds``, ``compile_seconds``).

What a speed change must keep the same: every output's content.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader

BYTE_FILES = ("map.png", "probability.png", "preview.png", "map.pgm", "map.yaml")
TIMINGS = ("kernel_seconds", "compile_seconds")


def _npz(path: Path) -> dict[str, tuple[str, tuple[int, ...], bytes]]:
    with np.load(path, allow_pickle=False) as arrays:
        return {name: (str(arrays[name].dtype), arrays[name].shape, arrays[name].tobytes())
                for name in arrays.files}


def _mcap(path: Path, log_time_order: bool) -> list[tuple[Any, ...]]:
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        return [(channel.topic, channel.message_encoding, tuple(sorted(channel.metadata.items())),
                 schema.name if schema else None, message.log_time, message.publish_time,
                 message.data)
                for schema, channel, message in reader.iter_messages(log_time_order=log_time_order)]


def _summary(path: Path) -> dict[str, Any]:
    summary: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    for key in TIMINGS:
        summary.pop(key, None)
    return summary


def compare(a: Path, b: Path) -> bool:
    """Print one line per output file; whether all are the same."""
    same = True

    def report(name: str, equal: bool, note: str = "") -> None:
        nonlocal same
        same &= equal
        print(f"{name:16s} {'same' if equal else 'DIFFERENT'}{note}")

    for name in BYTE_FILES:
        report(name, (a / name).read_bytes() == (b / name).read_bytes())
    report("grid.npz", _npz(a / "grid.npz") == _npz(b / "grid.npz"))
    decoded = all(_mcap(a / "map.mcap", order) == _mcap(b / "map.mcap", order) for order in (True, False))
    byte_equal = (a / "map.mcap").read_bytes() == (b / "map.mcap").read_bytes()
    report("map.mcap", decoded, "" if byte_equal or not decoded else " (decoded equal; bytes differ)")
    report("summary.json", _summary(a / "summary.json") == _summary(b / "summary.json"))
    return same


def main() -> None:
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(0 if compare(Path(sys.argv[1]), Path(sys.argv[2])) else 1)


if __name__ == "__main__":
    main()
