"""The command line, end to end through click's CliRunner."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner, Result

from sonarmap.cli import main
from sonarmap.io.export import OUTPUT_FILES

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = str(ROOT / "samples" / "square_room.csv")
HEADER = "time,x,y,theta,sensor,range"


def run(*args: str) -> Result:
    result = CliRunner().invoke(main, list(args))
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception  # a traceback would reach the user: fail loudly
    return result


def log_file(tmp_path: Path, *rows: str) -> str:
    path = tmp_path / "log.csv"
    path.write_text("\n".join([HEADER, *rows]) + "\n", encoding="utf-8")
    return str(path)


def test_fuse_writes_every_output_and_says_where_the_map_is(tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = run("fuse", SAMPLE, "--out", str(out))
    assert result.exit_code == 0, result.output
    assert result.stdout.strip() == f"map: {out / 'map.png'}"
    assert "fused 2,400 of 2,400 readings" in result.stderr
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)
    assert "map.mcap" in OUTPUT_FILES and (out / "map.mcap").stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["logs"] == [SAMPLE]


def test_fuse_with_each_shipped_config_and_overrides(tmp_path: Path) -> None:
    for config in sorted((ROOT / "configs").glob("*.yaml")):
        out = tmp_path / config.stem
        result = run("fuse", SAMPLE, "-o", str(out), "-c", str(config), "-q",
                     "--set", "grid.resolution_m=0.05")
        assert result.exit_code == 0, result.output
        assert result.stderr == ""
        assert json.loads((out / "summary.json").read_text())["grid"]["resolution_m"] == 0.05


def test_several_logs_fuse_into_one_grid(tmp_path: Path) -> None:
    first = log_file(tmp_path, "0,0,0,0,0,2.0")
    second = tmp_path / "second.csv"
    second.write_text(HEADER + "\n0,10,0,0,0,2.0\n", encoding="utf-8")
    out = tmp_path / "out"
    assert run("fuse", first, str(second), "-o", str(out), "-q").exit_code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["readings"]["used"] == 2
    assert summary["grid"]["width"] * 0.1 > 12.0


@pytest.mark.parametrize(("rows", "message"), [
    (["0,0,0,0,0,2.0", "0,0,0,0,0,abc"], "log.csv:3: column 'range' = 'abc': not a number"),
    (["0,0,0,0,0,2.0", "0,0,0,0,0"], "log.csv:3: expected 6 fields, got 5"),
    (["1,0,0,0,0,2.0", "0,0,0,0,0,2.0"], "log.csv:3: column 'time' = '0': time goes backwards"),
    (["0,0,0,0,20,2.0"], "log.csv:2: column 'sensor' = '20': unknown transducer"),
    ([], "no readings after the header"),
])
def test_bad_input_is_one_line_exit_1_and_no_output(tmp_path: Path, rows, message) -> None:
    out = tmp_path / "out"
    result = run("fuse", log_file(tmp_path, *rows), "--out", str(out))
    assert result.exit_code == 1
    assert message in result.stderr
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("Error: ")
    assert not out.exists()


def test_skip_bad_counts_malformed_rows(tmp_path: Path) -> None:
    out = tmp_path / "out"
    log = log_file(tmp_path, "0,0,0,0,0,2.0", "0,0,0,0,0,abc", "0,0,0,0,2,2.5")
    result = run("fuse", log, "--out", str(out), "--skip-bad")
    assert result.exit_code == 0, result.output
    assert "skipped: malformed_row 1" in result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["readings"] == {"read": 3, "used": 2, "skipped": {"malformed_row": 1},
                                   "no_echo_cleared": 0}
    assert "log.csv:3: column 'range'" in summary["problems"][0]


def test_missing_log_and_unwritable_out_are_one_line_each(tmp_path: Path) -> None:
    result = run("fuse", str(tmp_path / "absent.csv"), "--out", str(tmp_path / "out"))
    assert result.exit_code == 1
    assert result.stderr == f"Error: {tmp_path / 'absent.csv'}: no such file\n"
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where a directory should be")
    result = run("fuse", SAMPLE, "--out", str(blocker / "out"))
    assert result.exit_code == 1
    assert "cannot write there" in result.stderr and result.stderr.count("\n") == 1


@pytest.mark.parametrize(("args", "code", "message"), [
    (["--set", "grid.resolution_m=!!float abc"], 2, "grid.resolution_m: value is not valid YAML"),
    (["--set", "decay.kind=distance", "--set", "decay.sigma_m=1.0e-200"], 2, ">= 0.001"),
    (["--set", "grid.margin_m=1.0e+308"], 2, "grid.margin_m: expected a value <= 1000"),
    (["--set", "sensors.no_echo=no"], 2, "quote it"),
    (["--set", "output.png_scale=0"], 2, "output.png_scale: expected a value >= 1"),
])
def test_hostile_overrides_are_one_line_usage_errors(tmp_path: Path, args, code, message) -> None:
    out = tmp_path / "out"
    result = run("fuse", SAMPLE, "-o", str(out), *args)
    assert result.exit_code == code and message in result.stderr
    assert result.stderr.count("\n") == 1 and not out.exists()


def test_absurd_poses_and_outputs_are_one_line_input_errors(tmp_path: Path) -> None:
    far = log_file(tmp_path, "0,1e300,0,0,0,2.0")
    result = run("fuse", far, "-o", str(tmp_path / "out"))
    assert result.exit_code == 1 and "beyond what a grid of 0.1 m cells can address" in result.stderr
    assert not (tmp_path / "out").exists()
    for out in ("", SAMPLE):  # empty, and an existing file
        result = run("fuse", SAMPLE, "-o", out)
        assert result.exit_code == 1 and result.stderr.startswith("Error: --out")


def test_a_yaml_1_1_exponent_is_a_number(tmp_path: Path) -> None:
    result = run("fuse", SAMPLE, "-o", str(tmp_path / "o"), "-q", "--set", "grid.resolution_m=5e-2")
    assert result.exit_code == 0, result.output


def test_outputs_are_not_overwritten_without_overwrite(tmp_path: Path) -> None:
    out = str(tmp_path / "out")
    assert run("fuse", SAMPLE, "-o", out, "-q").exit_code == 0
    again = run("fuse", SAMPLE, "-o", out, "-q")
    assert again.exit_code == 1 and "pass --overwrite" in again.stderr
    assert run("fuse", SAMPLE, "-o", out, "-q", "--overwrite").exit_code == 0


def test_config_errors_exit_2_and_write_nothing(tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = run("fuse", SAMPLE, "-o", str(out), "--set", "grid.resolutoin_m=0.05")
    assert result.exit_code == 2
    assert "grid.resolutoin_m: unknown key (did you mean 'resolution_m'?)" in result.stderr
    assert not out.exists()
    bad = tmp_path / "bad.yaml"
    bad.write_text("beam:\n  model: cubic\n")
    result = run("fuse", SAMPLE, "-o", str(out), "-c", str(bad))
    assert result.exit_code == 2 and f"{bad}:2: beam.model: expected one of" in result.stderr


def test_unknown_options_are_usage_errors() -> None:
    assert run("fuse", SAMPLE, "--out", "x", "--frobnicate").exit_code == 2
    assert run("fuse", "--out", "x").exit_code == 2  # no LOG


def test_config_show_prints_a_loadable_documented_config(tmp_path: Path) -> None:
    result = run("config", "show", "--set", "beam.model=quadratic")
    assert result.exit_code == 0
    assert "beam_width_deg: 30.0  # ω, full width of the main lobe" in result.stdout
    assert yaml.safe_load(result.stdout)["beam"]["model"] == "quadratic"


def test_help_explains_the_log_format_outputs_and_exit_codes() -> None:
    text = run("fuse", "--help").stdout
    for words in ("time,x,y,theta,sensor,range", "REP 117", "map.pgm, map.yaml", "--skip-bad",
                  "Exit status", "--set"):
        assert words in text
    assert "fuse" in run("--help").stdout
    assert run("--version").stdout.startswith("sonarmap, version ")


def test_progress_bar_runs_only_on_a_terminal(monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    import sys

    from sonarmap.cli.fuse_cmd import _progress_bar

    with _progress_bar(enabled=True) as progress:
        assert progress is None  # captured stderr is not a terminal
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    with _progress_bar(enabled=False) as progress:
        assert progress is None  # --quiet
    with _progress_bar(enabled=True) as progress:
        assert progress is not None
        progress(500, 1000)
        progress(1000, 1000)
    shown = capsys.readouterr().err
    assert "fusing readings" in shown and "100%" in shown
