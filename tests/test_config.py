"""Configuration: the shipped files, the defaults, and errors that name file, line and key."""

from __future__ import annotations

from pathlib import Path

import pytest

from sonarmap.config import (
    BeamModelName,
    Config,
    DecayKind,
    IntegratorName,
    config_to_yaml,
    load_config,
)
from sonarmap.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "c.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def test_default_yaml_mirrors_the_built_in_defaults() -> None:
    assert load_config(ROOT / "configs" / "default.yaml") == Config()
    assert load_config() == Config()


def test_the_shipped_configs_choose_what_their_names_say() -> None:
    quadratic = load_config(ROOT / "configs" / "quadratic.yaml")
    assert (quadratic.beam.model, quadratic.integrator.method) == (
        BeamModelName.QUADRATIC, IntegratorName.BAYES)
    exponential = load_config(ROOT / "configs" / "exponential.yaml")
    assert (exponential.beam.model, exponential.integrator.method) == (
        BeamModelName.EXPONENTIAL, IntegratorName.BAYES)
    addition = load_config(ROOT / "configs" / "addition.yaml")
    assert (addition.beam.model, addition.integrator.method) == (
        BeamModelName.EXPONENTIAL, IntegratorName.ADDITION)
    assert addition.decay.kind is DecayKind.CONSTANT


def test_the_paper_hardware_is_the_default() -> None:
    sensors = Config().sensors
    assert (sensors.count, sensors.spacing_deg, sensors.beam_width_deg) == (20, 18.0, 30.0)
    assert (sensors.min_range_m, sensors.max_range_m) == (0.2, 7.0)
    assert Config().grid.resolution_m == 0.1


def test_shown_config_is_a_config_file_that_loads_back(tmp_path: Path) -> None:
    config = load_config(None, ["beam.model=quadratic", "grid.size_m=[4, 5]",
                                "grid.extent=fixed", "output.draw_path=false"])
    assert load_config(write(tmp_path, config_to_yaml(config))) == config
    assert load_config(write(tmp_path, config_to_yaml(config, comments=False))) == config


def test_partial_files_keep_defaults_and_overrides_win(tmp_path: Path) -> None:
    path = write(tmp_path, "grid:\n  resolution_m: 0.05\n")
    config = load_config(path, ["grid.resolution_m=0.02", "sensors.count=24"])
    assert config.grid.resolution_m == 0.02
    assert config.sensors.count == 24
    assert config.sensors.max_range_m == 7.0


@pytest.mark.parametrize(("text", "fragments"), [
    ("grid:\n  resolutoin_m: 0.1\n", ["c.yaml:2", "grid.resolutoin_m", "did you mean 'resolution_m'"]),
    ("grid:\n  resolution_m: -0.1\n", ["c.yaml:2", "grid.resolution_m", "> 0", "-0.1"]),
    ("grid:\n  resolution_m: fine\n", ["c.yaml:2", "expected a finite number", "'fine'"]),
    ("sensors:\n  count: 20.5\n", ["c.yaml:2", "sensors.count", "expected an integer"]),
    ("beam:\n  model: cubic\n", ["beam.model", "quadratic, exponential, exponential_simplified"]),
    ("output:\n  draw_path: 1\n", ["output.draw_path", "true or false"]),
    ("grid:\n  origin_m: [1]\n", ["grid.origin_m", "list of 2 numbers"]),
    ("beams:\n  model: quadratic\n", ["c.yaml:1", "unknown key (did you mean 'beam'?)"]),
    ("grid: 0.1\n", ["grid", "expected a mapping"]),
    ("grid:\n  resolution_m: 0.1\n  resolution_m: 0.2\n", ["c.yaml:3", "given twice"]),
    ("grid: [unclosed\n", ["c.yaml:2", "not valid YAML"]),
    ("sensors:\n  min_range_m: 8\n", ["sensors.min_range_m", "below sensors.max_range_m"]),
    ("grid:\n  resolution_m: 0.5\n", ["sensors.max_error_m", "half of grid.resolution_m"]),
    ("integrator:\n  max_confidence: 0.995\n", ["integrator.max_confidence", "<= 0.99"]),
    ("sensors:\n  beam_width_deg: 90\n", ["sensors.beam_width_deg", "< 90"]),
    ("decision:\n  empty_threshold: 0.6\n", ["decision.empty_threshold", "< 0.5"]),
])
def test_file_errors_name_file_line_key_and_what_is_valid(tmp_path: Path, text: str,
                                                          fragments: list[str]) -> None:
    with pytest.raises(ConfigError) as caught:
        load_config(write(tmp_path, text))
    for fragment in fragments:
        assert fragment in str(caught.value)


@pytest.mark.parametrize(("override", "fragments"), [
    ("grid.resolution_m", ["expected KEY=VALUE"]),
    ("grid.resolution_m=", ["expected KEY=VALUE"]),
    ("grid.nope=1", ["--set grid.nope=1", "grid.nope", "unknown key"]),
    ("grid.resolution_m.x=1", ["--set grid.resolution_m.x=1", "expected a finite number"]),
    ("sensors.firing=random", ["sensors.firing", "interlaced, sequential"]),
    ("grid.size_m=[1, 2", ["not valid YAML"]),
])
def test_override_errors_name_the_override(override: str, fragments: list[str]) -> None:
    with pytest.raises(ConfigError) as caught:
        load_config(None, [override])
    for fragment in fragments:
        assert fragment in str(caught.value)


def test_an_override_cannot_descend_into_a_value(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="is a value, not a section"):
        load_config(write(tmp_path, "grid:\n  resolution_m: 0.1\n"), ["grid.resolution_m.x=1"])


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "absent.yaml")


def test_empty_file_and_empty_sections_mean_defaults(tmp_path: Path) -> None:
    assert load_config(write(tmp_path, "# nothing\n")) == Config()
    assert load_config(write(tmp_path, "grid:\n  # resolution_m: 0.2\n")) == Config()


def test_unsafe_yaml_is_a_config_error_naming_the_line(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"c.yaml:4: beam.model: cannot read the value"):
        load_config(write(tmp_path, "grid:\n  resolution_m: 0.1\nbeam:\n  model: !!python/name:os.system\n"))
    with pytest.raises(ConfigError, match=r"c.yaml:2: grid.resolution_m: cannot read the value"):
        load_config(write(tmp_path, "grid:\n  resolution_m: !!float abc\n"))


def test_degrees_become_radians_only_through_the_named_properties() -> None:
    sensors = load_config(None, ["sensors.beam_width_deg=60", "sensors.spacing_deg=-15"]).sensors
    assert sensors.beam_width_rad == pytest.approx(1.0471975511965976)
    assert sensors.spacing_rad == pytest.approx(-0.2617993877991494)
