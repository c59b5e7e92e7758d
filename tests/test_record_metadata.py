"""Metadata records in a native recording: what ``sonarmap record`` says about a recording."""

from __future__ import annotations

import contextlib
from pathlib import Path

from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader

from sonarmap.io.native_mcap import NativeMcapWriter


def metadata(path: Path) -> list[tuple[str, dict[str, str]]]:
    with path.open("rb") as stream:
        return [(m.name, dict(m.metadata)) for m in make_reader(stream).iter_metadata()]


def test_metadata_records_read_back_in_order(tmp_path: Path) -> None:
    out = tmp_path / "r.mcap"
    with NativeMcapWriter(out, streaming=True) as writer:
        writer.add_metadata("sonarmap.start", {"port": "loop://"})
        writer.write_reading({"time": 1.0, "x": 0, "y": 0, "theta": 0, "sensor": 0, "range": 1.0})
        writer.add_metadata("sonarmap.gap", {"start_s": "1.5", "end_s": "2.5"})
    assert metadata(out)[1:] == [("sonarmap.start", {"port": "loop://"}),
                                 ("sonarmap.gap", {"start_s": "1.5", "end_s": "2.5"})]
    assert metadata(out)[0][0] == "sonarmap"


def test_metadata_of_a_recording_cut_short_reads_back(tmp_path: Path) -> None:
    out, cut = tmp_path / "r.mcap", tmp_path / "cut.mcap"
    with NativeMcapWriter(out, streaming=True) as writer:
        writer.add_metadata("sonarmap.gap", {"reason": "unplugged"})
        writer.flush()
        cut.write_bytes(out.read_bytes())  # no footer, as after kill -9
    found = []
    with cut.open("rb") as stream, contextlib.suppress(EndOfFile):  # the file ends mid-record
        for record in NonSeekingReader(stream).iter_metadata():
            found.append((record.name, dict(record.metadata)))
    assert ("sonarmap.gap", {"reason": "unplugged"}) in found
