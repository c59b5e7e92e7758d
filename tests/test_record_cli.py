"""The ``record`` and ``fake-device`` commands' boundaries: listing, usage errors, exit codes."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner

from sonarmap.cli import main


def test_without_a_port_the_serial_ports_are_listed() -> None:
    result = CliRunner().invoke(main, ["record"])
    assert result.exit_code == 0
    assert "--port PORT" in result.output


def test_usage_errors_exit_2(tmp_path: Path) -> None:
    runner = CliRunner()
    assert runner.invoke(main, ["record", "--port", "loop://"]).exit_code == 2
    both = runner.invoke(main, ["record", "--port", "loop://", "--out", str(tmp_path / "r.mcap"),
                                "--duration", "1", "--readings", "5"])
    assert both.exit_code == 2 and "not both" in both.output
    suffix = runner.invoke(main, ["record", "--port", "loop://", "--out", str(tmp_path / "r.csv")])
    assert suffix.exit_code == 2


def test_an_existing_output_is_refused_before_the_device_is_opened(tmp_path: Path) -> None:
    out = tmp_path / "r.mcap"
    out.write_bytes(b"keep me")
    result = CliRunner().invoke(main, ["record", "--port", "/nonexistent/tty", "--out", str(out)])
    assert result.exit_code == 1 and "--overwrite" in result.output
    assert out.read_bytes() == b"keep me"


def test_a_device_that_cannot_be_opened_is_exit_1_and_leaves_no_file(tmp_path: Path) -> None:
    out = tmp_path / "r.mcap"
    result = CliRunner().invoke(main, ["record", "--port", "/nonexistent/tty", "--out", str(out)])
    assert result.exit_code == 1 and "cannot open" in result.output
    assert not out.exists()


def test_loop_url_records_what_is_echoed_nothing_from_silence(tmp_path: Path) -> None:
    out = tmp_path / "r.mcap"
    result = CliRunner().invoke(main, ["record", "--port", "loop://", "--out", str(out),
                                       "--duration", "0.2", "--quiet"])
    assert result.exit_code == 0, result.output
    assert "recorded 0 readings" in result.output and out.exists()


def test_fake_device_help_says_how_to_try_record() -> None:
    result = CliRunner().invoke(main, ["fake-device", "--help"])
    assert result.exit_code == 0 and "sonarmap record --port" in result.output
