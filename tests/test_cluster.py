"""Fusion on a Dask cluster (sonarmap.cluster, fuse --scheduler, fuse --each on a cluster):
the map is the one of a single process, bit for bit, on a real LocalCluster."""

from __future__ import annotations

import dataclasses
import functools
import json
import sys
from collections.abc import Iterator
from pathlib import Path

import distributed  # the test extra installs it: CI tests on a real LocalCluster
import numpy as np
import pytest
from click.testing import CliRunner

from sonarmap.batch import beams_from_logs
from sonarmap.cli import main
from sonarmap.cluster import ClusterIntegration, dask_client, worker_slots
from sonarmap.config import load_config
from sonarmap.each import EACH_INDEX, fuse_each
from sonarmap.errors import ClusterError
from sonarmap.fuse import fuse, fuse_logs, fuse_sources
from sonarmap.integrate import Integration
from sonarmap.integrators import INTEGRATORS
from sonarmap.io import iter_log, log_options, read_log
from sonarmap.tiles import TiledState

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / "samples" / "laboratory.csv"
OFFICE = ROOT / "samples" / "office.csv"
CORRIDOR = ROOT / "samples" / "corridor.mcap"


@pytest.fixture(scope="module")
def client() -> Iterator[distributed.Client]:
    """One LocalCluster for the module: 2 worker processes of 1 thread."""
    with dask_client("local", workers=2) as dask:
        yield dask


@pytest.fixture(scope="module")
def address(client: distributed.Client) -> str:
    return str(client.scheduler.address)


CONFIGS = {
    "default": (None, []),
    "quadratic, 0.05 m": ("quadratic.yaml", ["grid.resolution_m=0.05"]),
    "exponential, distance decay": ("exponential.yaml", ["decay.kind=distance"]),
    "addition, constant decay": ("addition.yaml", []),
    "addition, clearing no-echo": ("addition.yaml", ["sensors.no_echo=clear", "decay.kind=none"]),
}


@pytest.mark.parametrize("name", CONFIGS)
def test_the_cluster_makes_the_map_of_one_process_bit_for_bit(client: distributed.Client,
                                                              name: str) -> None:
    """Two logs in chunks of 300 readings (several chunks in flight), every integrator and decay."""
    config_file, settings = CONFIGS[name]
    config = load_config(ROOT / "configs" / config_file if config_file else None, settings)
    options = log_options(config)
    sources = [functools.partial(iter_log, log, options, 300) for log in (LAB, OFFICE)]
    one = fuse_sources(sources, config)
    many = fuse_sources(sources, config, integration=ClusterIntegration.on(client))
    assert np.array_equal(many.state.dense(), one.state.dense())
    assert np.array_equal(many.labels(), one.labels())
    assert sorted((tj, ti) for tj, ti, _ in many.state.tiles()) == sorted(
        (tj, ti) for tj, ti, _ in one.state.tiles())  # the same tiles held
    assert many.summary["cells_updated"] == one.summary["cells_updated"] > 0
    drop = {"kernel_seconds", "compile_seconds"}
    assert ({k: v for k, v in many.summary.items() if k not in drop}
            == {k: v for k, v in one.summary.items() if k not in drop})


def test_every_worker_thread_owns_a_band_of_rows(client: distributed.Client) -> None:
    config = load_config()
    log = read_log(LAB, log_options(config))
    grid = fuse_logs([log], config).grid
    chunk = beams_from_logs([log], config)[1]
    kernel = ClusterIntegration(client, grid, config)
    assert len(worker_slots(client)) == 2
    kernel.integrate(chunk)
    assert len(kernel.bands) == 2 and len(set(kernel.workers)) == 2
    state = kernel.finish()
    kernel.close()
    alone = TiledState(INTEGRATORS[config.integrator.method].initial, *grid.shape)
    Integration(alone, grid, config).integrate(chunk)
    assert np.array_equal(state.dense(), alone.dense())


def test_an_empty_log_gives_the_initial_grid(client: distributed.Client, tmp_path: Path) -> None:
    log = tmp_path / "nothing.csv"
    log.write_text("time,x,y,theta,sensor,range\n0,1,1,0,0,\n")  # one no-echo reading, ignored
    config = load_config()
    one = fuse([log], config)
    many = fuse([log], config, integration=ClusterIntegration.on(client))
    assert np.array_equal(many.state.dense(), one.state.dense())
    assert many.summary["cells_updated"] == 0


def test_fuse_scheduler_writes_the_outputs_of_one_process(address: str, tmp_path: Path) -> None:
    runner = CliRunner()
    alone = runner.invoke(main, ["fuse", str(LAB), str(CORRIDOR), "-o", str(tmp_path / "one"), "-j1"])
    assert alone.exit_code == 0, alone.output
    dask = runner.invoke(main, ["fuse", str(LAB), str(CORRIDOR), "-o", str(tmp_path / "dask"),
                                "--scheduler", address])
    assert dask.exit_code == 0, dask.output
    with np.load(tmp_path / "one" / "grid.npz") as one, np.load(tmp_path / "dask" / "grid.npz") as many:
        assert one.files == many.files
        for name in one.files:
            assert np.array_equal(one[name], many[name]), name
    assert (tmp_path / "one" / "map.mcap").read_bytes() == (tmp_path / "dask" / "map.mcap").read_bytes()


def test_jobs_with_a_remote_scheduler_is_a_usage_error(address: str, tmp_path: Path) -> None:
    result = CliRunner().invoke(main, ["fuse", str(LAB), "-o", str(tmp_path), "--scheduler", address,
                                       "-j", "3"])
    assert result.exit_code == 2
    assert "--jobs sets the workers of --scheduler local" in result.output
    assert not any(tmp_path.iterdir())


def test_each_on_the_cluster(client: distributed.Client, tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("time,x,y,theta,sensor,range\n0,1,1,0,0,oops\n")
    config = load_config()
    outcomes = fuse_each([LAB, bad, OFFICE], tmp_path / "maps", config, client=client)
    assert [o.ok for o in outcomes] == [True, False, True]
    assert "bad.csv:2" in str(outcomes[1].error)
    for log, outcome in ((LAB, outcomes[0]), (OFFICE, outcomes[2])):
        with np.load(tmp_path / "maps" / outcome.out_dir / "grid.npz") as written:
            assert np.array_equal(written["labels"], fuse([log], config).labels())
    index = json.loads((tmp_path / "maps" / EACH_INDEX).read_text())
    assert [entry["status"] for entry in index["logs"]] == ["ok", "failed", "ok"]
    assert not (tmp_path / "maps" / "bad").exists()


def test_each_with_scheduler_on_the_command_line(address: str, tmp_path: Path) -> None:
    result = CliRunner().invoke(main, ["fuse", "--each", str(LAB), str(OFFICE), "-o", str(tmp_path),
                                       "--scheduler", address])
    assert result.exit_code == 0, result.output
    index = json.loads((tmp_path / EACH_INDEX).read_text())
    assert [entry["out_dir"] for entry in index["logs"]] == ["laboratory", "office"]
    assert (tmp_path / "office" / "map.png").is_file()


def test_without_dask_scheduler_says_how_to_install_it(monkeypatch: pytest.MonkeyPatch,
                                                       tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed now fails
    with pytest.raises(ClusterError, match=r"pip install 'sonarmap\[distributed\]'"), \
            dask_client("local"):
        pass
    result = CliRunner().invoke(main, ["fuse", str(LAB), "-o", str(tmp_path / "out"),
                                       "--scheduler", "local"])
    assert result.exit_code == 1
    assert "install it with: pip install 'sonarmap[distributed]'" in result.output
    assert not (tmp_path / "out").exists()


def test_a_scheduler_that_does_not_answer_is_named() -> None:
    with pytest.raises(ClusterError, match=r"--scheduler tcp://127\.0\.0\.1:9: no Dask scheduler"), \
            dask_client("tcp://127.0.0.1:9", timeout_s=1.0):
        pass


def test_a_cluster_without_workers_is_named() -> None:
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as empty, \
            pytest.raises(ClusterError, match="the Dask cluster has no workers"):
        worker_slots(empty)


def test_an_error_in_a_task_stops_the_fusion_where_it_happened(client: distributed.Client) -> None:
    """A task that raises on a worker raises in the client, at the latest when the bands are
    collected, and closing cancels what is still queued."""
    config = load_config()
    log = read_log(LAB, log_options(config))
    grid = fuse_logs([log], config).grid
    chunk = beams_from_logs([log], config)[1]
    broken = dataclasses.replace(chunk, beam_width_rad=np.empty(0))  # the task indexes past it
    kernel = ClusterIntegration(client, grid, config)
    try:
        with pytest.raises(IndexError):
            kernel.integrate(chunk)
            kernel.integrate(broken)
            kernel.finish()
    finally:
        kernel.close()
    assert kernel.bands == [] and not kernel.in_flight
