"""``sonarmap fake-device``: a simulated robot to try ``sonarmap record`` on without hardware."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import click
import numpy as np

from sonarmap.cli.errors import reports_errors
from sonarmap.cli.options import config_options
from sonarmap.config import load_config
from sonarmap.devices.fake_device import DEFAULT_ROBOT, FAKE_PROTOCOLS, FakeDevice, device_run
from sonarmap.errors import OutputError
from sonarmap.io.csv_writer import write_csv_log
from sonarmap.readings import SonarLog
from sonarmap.record.protocols.arcos_wire import ROBOTS
from sonarmap.record.protocols.base import Reading
from sonarmap.world import load_world


@click.command("fake-device")
@click.argument("world_path", metavar="WORLD.yaml", type=click.Path(readable=False, path_type=Path))
@click.option("--protocol", type=click.Choice(FAKE_PROTOCOLS), default="csv", show_default=True,
              help="What the device speaks (as `sonarmap record --protocol`).")
@click.option("--tcp", "tcp_text", metavar="HOST:PORT",
              help="Listen on a TCP port (record with --port socket://HOST:PORT; port 0: any "
                   "free one) instead of a pseudo-terminal.")
@click.option("--rate", type=click.FloatRange(min=0.1, max=2000), default=10.0, show_default=True,
              metavar="HZ", help="Firing rounds (csv) or SIPs (arcos) a second.")
@click.option("--robot", type=click.Choice(list(ROBOTS)), default=DEFAULT_ROBOT, show_default=True,
              help="arcos: the Pioneer model it claims to be (its units and sonar poses).")
@click.option("--seed", type=click.IntRange(min=0), metavar="N", help="Seed the simulator's noise.")
@click.option("--log", "log_text", metavar="LOG.csv", type=click.Path(readable=False),
              help="On exit, write every reading served, as a recorder decodes it, to this CSV log.")
@click.option("--linger", type=click.FloatRange(min=0), default=2.0, show_default=True, metavar="S",
              help="Keep serving S seconds after the run is complete, then exit.")
@config_options
@click.option("--overwrite", is_flag=True, help="Replace an existing --log.")
@reports_errors
def fake_device_command(world_path: Path, protocol: str, tcp_text: str | None, rate: float,
                        robot: str, seed: int | None, log_text: str | None, linger: float,
                        config_path: Path | None, thresholds_path: Path | None,
                        overrides: Sequence[str], overwrite: bool) -> None:
    """Play a simulated run of WORLD as a serial device that `sonarmap record` can record.

    \b
    The run is `sonarmap simulate`'s (the same world, config and seed).  The
    device appears as a pseudo-terminal (its path is printed) or, with --tcp,
    as a TCP port (socket://HOST:PORT):
      csv    prints a header and one reading a line, as a microcontroller would,
             one firing round every 1/--rate s, from 0.2 s after a client opens it
      arcos  a Pioneer (--robot) speaking ARCOS: answers the SYNC handshake,
             accepts OPEN, ENABLE, SONAR, PULSE, CLOSE, and sends a standard SIP
             every 1/--rate s with the odometry and the sonar readings of one
             firing round of the robot's own 16 sonars, in its units; without a
             command for 2 s (no PULSE) it stops sending

    \b
    Try it:
      sonarmap fake-device samples/worlds/office.yaml --protocol arcos
      sonarmap record --port /dev/pts/N --protocol arcos --out rec.mcap
      sonarmap fuse rec.mcap --out map/

    \b
    Exit status: 0 done (run complete, or Ctrl-C); 1 --log exists or cannot be
    written; 2 bad usage, config or world file.
    """
    config = load_config(config_path, overrides, thresholds_path)
    world = load_world(world_path)
    log_path = Path(log_text) if log_text is not None else None
    if log_path is not None and log_path.exists() and not overwrite:
        raise OutputError(f"{log_path}: exists; pass --overwrite to replace it")
    tcp = _address(tcp_text) if tcp_text is not None else None
    run = device_run(world, config.sensors, protocol, robot, seed)
    device = FakeDevice(run, protocol, sensors=config.sensors, rate_hz=rate, tcp=tcp, robot=robot)
    click.echo(f"device: {device.address()}")
    click.echo(f"record with: sonarmap record --port {device.address()} --protocol {protocol} "
               f"--out rec.mcap", err=True)
    finished_at: list[float] = []

    def done() -> bool:
        if device.finished and not finished_at:
            finished_at.append(time.monotonic())
        return bool(finished_at) and time.monotonic() - finished_at[0] >= linger

    try:
        device.serve(until=done)
    except KeyboardInterrupt:
        pass
    finally:
        device.close()
    click.echo(f"served {len(device.served):,} readings in {device.sessions} session(s)", err=True)
    if log_path is not None:
        write_csv_log(log_path, _served_log(device.served, str(world_path)), overwrite=overwrite)
        click.echo(f"log: {log_path}")


def _address(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit():
        raise click.BadParameter(f"{text!r}: expected HOST:PORT, e.g. 127.0.0.1:8101",
                                 param_hint="'--tcp'")
    return host or "127.0.0.1", int(port)


def _served_log(served: list[Reading], source: str) -> SonarLog:
    def column(values: list[float]) -> np.ndarray:
        return np.asarray(values, dtype=np.float64)

    mounts = bool(served) and served[0].mount is not None
    return SonarLog(
        source, column([r.time_s for r in served]), column([r.x_m for r in served]),
        column([r.y_m for r in served]), column([r.theta_rad for r in served]),
        np.asarray([r.sensor for r in served], dtype=np.int64), column([r.range_m for r in served]),
        mount_x_m=column([r.mount[0] for r in served if r.mount]) if mounts else None,
        mount_y_m=column([r.mount[1] for r in served if r.mount]) if mounts else None,
        mount_yaw_rad=column([r.mount[2] for r in served if r.mount]) if mounts else None,
    )
