"""The ``sonarmap`` command line: a thin layer over the library, one module per command."""

from __future__ import annotations

import click

from sonarmap import __version__
from sonarmap.cli.config_cmd import config_group
from sonarmap.cli.convert_cmd import convert_command
from sonarmap.cli.doors_cmd import detect_doors_group
from sonarmap.cli.fake_device_cmd import fake_device_command
from sonarmap.cli.fuse_cmd import fuse_command
from sonarmap.cli.info_cmd import info_command
from sonarmap.cli.paper_cmd import paper_command
from sonarmap.cli.record_cmd import record_command
from sonarmap.cli.score_cmd import score_command
from sonarmap.cli.simulate_cmd import simulate_command


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="sonarmap")
def main() -> None:
    """Certainty-grid maps from sonar range readings.

    sonarmap fuses logged sonar readings into an occupancy grid with the beam
    models and integrators of "Statistical Approach to Range-Data Fusion and
    Interpretation", and writes maps to look at (PNG) and to load (ROS
    map_server PGM + YAML, NumPy npz).  Run `sonarmap COMMAND --help` for details.
    """


main.add_command(fuse_command)
main.add_command(info_command)
main.add_command(detect_doors_group)
main.add_command(paper_command)
main.add_command(score_command)
main.add_command(config_group)
main.add_command(simulate_command)
main.add_command(convert_command)
main.add_command(record_command)
main.add_command(fake_device_command)
