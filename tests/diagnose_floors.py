"""Why the default config misses observed walls and free space (issue #4's floors).

For every shipped world this fuses the sample log (``samples/<world>.csv``) with a
config (the default unless ``--config``/``--set``), scores it against the world's
truth, and sorts every *missed* cell by the first reason that applies:

Missed wall cells (observed truly occupied, no cell labelled occupied within one cell):

``no_arc_specular``   no echo arc of any reading comes within one cell, and the wall there is
                      specular: every lobe that covers it meets it beyond the critical angle
                      (``beyond_critical`` counts those whose smallest incidence over the
                      covering lobes exceeds the critical angle)
``no_arc_diffuse``    no arc within one cell, diffuse wall: in no lobe's view (beam gaps,
                      shadowed by a nearer echo) or seen only by readings without an echo
``arc_outvoted``      an arc covers the cell's neighbourhood, but its occupancy ends at most 0.5:
                      emptiness of other readings outweighs it
``arc_weak``          an arc covers it, occupancy in (0.5, occupied_threshold]
``near_miss``         a cell labelled occupied lies two cells away (wall placement)

Missed free cells (observed truly free, not labelled empty):

``no_beam``           in no reading's empty region even at R - ε (``no_echo_only``: inside
                      the lobe of a reading without an echo, which ``no_echo: ignore`` drops)
``circle_cut``        inside some reading's R - ε region but no reading's confined one
                      (δ <= min(R, M) - ε): the safety circle's M cut it off
``labelled_occupied`` in a confined empty region, labelled occupied (an arc near a wall)
``weak``              in a confined empty region, occupancy in [empty_threshold, 0.5]
``contradicted``      in a confined empty region, occupancy in (0.5, occupied_threshold]

It also prints the band in front of the walls: the observed free cells within one cell of a
true wall, how many of them are labelled empty, and the free coverage away from it.

Beside the scores it prints the same two ratios over *sonar-observable* cells, a
denominator under evaluation, not a metric of ``sonarmap score``: from every reading the run
fires, from its true transducer pose, rays 0.5° apart across the lobe run to the first wall;
D is the nearest hit.  Free cells with their centre in the lobe within D - ε are observable
(what the reading's first echo lets any map clear); so are the wall cells within one cell of a
hit no further than D_e + ε, D_e the nearest hit that echoes directly (a rough surface, or a
smooth one met within its critical angle): where a first echo can come from.

Usage: python tests/diagnose_floors.py [--world W ...] [--config FILE] [--set KEY=VALUE ...]
(``make diagnose-floors``; the paper's circle: ``--set safety_circle.bound=circle``)
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import numpy.typing as npt

from sonarmap.batch import BeamChunk, join_chunks, transducer_poses
from sonarmap.config import Config, load_config
from sonarmap.decision import Label
from sonarmap.fuse import fuse_logs
from sonarmap.grid import grid_for
from sonarmap.io import log_options, read_log
from sonarmap.readings import RangeKind, classify_ranges
from sonarmap.ring import ring_mounts
from sonarmap.score import Raster, score, truth_on_map_grid, within_one_cell
from sonarmap.simulate import Simulation, simulate
from sonarmap.truth import TruthLabel, truth_raster, visible_cells
from sonarmap.world import World, load_world

ROOT = Path(__file__).resolve().parents[1]
WORLDS = ("specular_room", "laboratory", "corridor", "office")
BoolGrid = npt.NDArray[np.bool_]


def _lobe(cx: npt.NDArray[np.float64], cy: npt.NDArray[np.float64], x: float, y: float, yaw: float,
          half: float) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """Distance of every cell centre from a transducer, and whether it lies inside the lobe."""
    dx, dy = cx - x, cy - y
    delta = np.hypot(dx, dy)
    off = np.abs(np.remainder(np.arctan2(dy, dx) - yaw + math.pi, 2 * math.pi) - math.pi)
    return delta, off <= half


class Beams:
    """A :class:`sonarmap.fuse.BeamSink` keeping the beams the (last) fusion took."""

    def __init__(self) -> None:
        self.chunks: list[BeamChunk] = []

    def begin(self, time_span_s: tuple[float, float]) -> None:
        pass

    def add(self, chunk: BeamChunk) -> None:
        self.chunks.append(chunk)


def coverage(log_path: Path, config: Config, beams: Beams, shape: tuple[int, int],
             origin: tuple[float, float]) -> dict[str, npt.NDArray[np.int64]]:
    """Per cell, how many readings put it in their R - ε region, their confined region, an arc,
    or (without an echo) their lobe."""
    log = read_log(log_path, log_options(config))
    sensors = config.sensors
    res = config.grid.resolution_m
    cx = origin[0] + (np.arange(shape[1]) + 0.5)[None, :] * res
    cy = origin[1] + (np.arange(shape[0]) + 0.5)[:, None] * res
    half, eps = sensors.beam_width_rad / 2, sensors.max_error_m
    counts = {name: np.zeros(shape, dtype=np.int64) for name in ("reach", "confined", "arc", "no_echo")}
    batch = join_chunks(beams.chunks).batch
    confine = config.safety_circle.enabled and config.safety_circle.confine
    for k in range(len(batch)):
        if batch.empty_weight[k] != 1.0:  # a no-echo reading that clears (counted below)
            continue
        delta, inside = _lobe(cx, cy, batch.sensor_x_m[k], batch.sensor_y_m[k],
                              batch.sensor_yaw_rad[k], half)
        r, m = batch.range_m[k], batch.safe_radius_m[k]
        counts["reach"] += inside & (delta <= r - eps)
        end = (min(r, m) if confine else r) - eps
        counts["confined"] += inside & (delta <= end)
        if batch.occ_weight[k] > 0.0:  # not an echo across a doorway's opening
            counts["arc"] += inside & (np.abs(delta - r) <= eps)
    kinds = classify_ranges(log.range_m, sensors.min_range_m, sensors.max_range_m)
    sx, sy, syaw, _, _ = transducer_poses(log, sensors)
    for k in np.flatnonzero(kinds == RangeKind.NO_ECHO):
        delta, inside = _lobe(cx, cy, sx[k], sy[k], syaw[k], half)
        counts["no_echo"] += inside & (delta <= sensors.max_range_m)
    return counts


def _segment_geometry(world: World) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(a_x, a_y, b_x, b_y) of every wall segment and its critical angle (rad, π/2: diffuse)."""
    rows = [(a[0], a[1], b[0], b[1]) for (a, b), _ in world.segments()]
    critical = [s.critical_angle_rad for _, s in world.segments()]
    return np.array(rows, dtype=np.float64).reshape(-1, 4), np.array(critical)


def smallest_incidence(world: World, log_path: Path, config: Config, cells_xy: npt.NDArray[np.float64]
                       ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """For each wall cell centre: the critical angle of its nearest segment and the smallest
    incidence on it (angle from the segment's normal) over the lobes of the log that cover the
    cell's nearest wall point within range (inf: none)."""
    segs, critical = _segment_geometry(world)
    log = read_log(log_path, log_options(config))
    sx, sy, syaw, _, _ = transducer_poses(log, config.sensors)
    half = config.sensors.beam_width_rad / 2
    ax, ay, ex, ey = segs[:, 0], segs[:, 1], segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]
    crit_out = np.empty(len(cells_xy))
    best = np.full(len(cells_xy), np.inf)
    for n, (px, py) in enumerate(cells_xy):
        s = np.clip(((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey), 0.0, 1.0)
        dist = np.hypot(ax + s * ex - px, ay + s * ey - py)
        k = int(np.argmin(dist))
        wx, wy = ax[k] + s[k] * ex[k], ay[k] + s[k] * ey[k]
        crit_out[n] = critical[k]
        length = math.hypot(ex[k], ey[k])
        nx, ny = -ey[k] / length, ex[k] / length
        dx, dy = wx - sx, wy - sy
        delta = np.hypot(dx, dy)
        off = np.abs(np.remainder(np.arctan2(dy, dx) - syaw + math.pi, 2 * math.pi) - math.pi)
        inside = (off <= half) & (delta < config.sensors.max_range_m) & (delta > 1e-9)
        if inside.any():
            cos_inc = np.abs(dx[inside] * nx + dy[inside] * ny) / delta[inside]
            best[n] = float(np.arccos(np.clip(cos_inc.max(), -1.0, 1.0)))
    return crit_out, best


LOBE_RAYS = 61  # 0.5° apart across the paper's 30° lobe


def sonar_observable(world: World, sim: Simulation, config: Config, shape: tuple[int, int],
                     origin: tuple[float, float]) -> tuple[BoolGrid, BoolGrid]:
    """(free, wall) cells a first-echo sonar on the true path can observe (module docstring)."""
    sensors, res = config.sensors, config.grid.resolution_m
    rounds = np.searchsorted(np.round(sim.true_poses.time_s, 3), sim.log.time_s)
    theta = sim.true_poses.theta_rad[rounds]
    mx, my, myaw = ring_mounts(sensors)
    m = sim.log.sensor
    sx = sim.true_poses.x_m[rounds] + np.cos(theta) * mx[m] - np.sin(theta) * my[m]
    sy = sim.true_poses.y_m[rounds] + np.sin(theta) * mx[m] + np.cos(theta) * my[m]
    yaw = theta + myaw[m]
    segs, critical = _segment_geometry(world)
    ax, ay = segs[:, 0][None, :], segs[:, 1][None, :]
    ex, ey = (segs[:, 2] - segs[:, 0])[None, :], (segs[:, 3] - segs[:, 1])[None, :]
    length = np.hypot(ex, ey)
    cx = origin[0] + (np.arange(shape[1]) + 0.5)[None, :] * res
    cy = origin[1] + (np.arange(shape[0]) + 0.5)[:, None] * res
    half, eps = sensors.beam_width_rad / 2, sensors.max_error_m
    free, hits = np.zeros(shape, dtype=bool), np.zeros(shape, dtype=bool)
    fan = np.linspace(-half, half, LOBE_RAYS)
    for k in range(len(sx)):
        dx, dy = np.cos(yaw[k] + fan)[:, None], np.sin(yaw[k] + fan)[:, None]
        denominator = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((ax - sx[k]) * ey - (ay - sy[k]) * ex) / denominator
            u = ((ax - sx[k]) * dy - (ay - sy[k]) * dx) / denominator
        t = np.where((np.abs(denominator) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1), t, np.inf)
        seg = np.argmin(t, axis=1)
        dist = t[np.arange(LOBE_RAYS), seg]
        if not np.isfinite(dist).any():
            continue
        incidence = np.arccos(np.clip(np.abs(dx[:, 0] * ey[0, seg] - dy[:, 0] * ex[0, seg])
                                      / length[0, seg], 0.0, 1.0))
        reach = min(float(dist.min()), sensors.max_range_m)
        delta, inside = _lobe(cx, cy, sx[k], sy[k], yaw[k], half)
        free |= inside & (delta <= reach - eps)
        echoing = np.isfinite(dist) & (incidence <= critical[seg] + 1e-9) & (dist < sensors.max_range_m)
        if echoing.any():
            near = echoing & (dist <= dist[echoing].min() + eps)
            col = np.floor((sx[k] + dist[near] * dx[near, 0] - origin[0]) / res).astype(np.int64)
            row = np.floor((sy[k] + dist[near] * dy[near, 0] - origin[1]) / res).astype(np.int64)
            ok = (row >= 0) & (row < shape[0]) & (col >= 0) & (col < shape[1])
            hits[row[ok], col[ok]] = True
    return free, within_one_cell(hits)


def diagnose(world_name: str, config: Config) -> dict[str, object]:
    """Scores and the breakdown of missed cells for one world."""
    world = load_world(ROOT / "samples" / "worlds" / f"{world_name}.yaml")
    log_path = ROOT / "samples" / f"{world_name}.csv"
    beams = Beams()
    result = fuse_logs([read_log(log_path, log_options(config))], config, beam_sink=beams)
    grid = result.grid
    res = grid.resolution_m
    sim = simulate(world, config.sensors)
    truth_grid = grid_for(config.grid, world.bounds_m())  # as simulate --truth makes it
    truth = Raster(truth_raster(world, truth_grid), res, truth_grid.origin_x_m, truth_grid.origin_y_m)
    visible = Raster(visible_cells(world, truth_grid, sim.true_poses.x_m, sim.true_poses.y_m,
                                   config.sensors.max_range_m), res, truth_grid.origin_x_m,
                     truth_grid.origin_y_m)
    labels = Raster(result.labels(), res, grid.origin_x_m, grid.origin_y_m)
    p = result.occupancy()
    metrics = score(labels, p, truth, visible)
    t = truth_on_map_grid(truth, labels)
    observed = truth_on_map_grid(visible, labels, outside=0).astype(bool)
    occupied, empty = labels.cells == Label.OCCUPIED, labels.cells == Label.EMPTY
    counts = coverage(log_path, config, beams, grid.shape, (grid.origin_x_m, grid.origin_y_m))
    seen_walls = (t == TruthLabel.OCCUPIED) & within_one_cell(observed)
    missed_walls = seen_walls & ~within_one_cell(occupied)
    arc_near = within_one_cell(counts["arc"] > 0)
    p_near = _max_near(p)
    walls: dict[str, int] = {}
    no_arc = missed_walls & ~arc_near
    jj, ii = np.nonzero(no_arc)
    xy = np.column_stack([grid.origin_x_m + (ii + 0.5) * res, grid.origin_y_m + (jj + 0.5) * res])
    critical, incidence = smallest_incidence(world, log_path, config, xy)
    specular = critical < math.pi / 2 - 1e-9
    walls["no_arc_specular"] = int(np.count_nonzero(specular))
    walls["  beyond_critical"] = int(np.count_nonzero(specular & (incidence > critical)))
    walls["  in_no_lobe"] = int(np.count_nonzero(~np.isfinite(incidence)))
    walls["no_arc_diffuse"] = int(np.count_nonzero(~specular))
    rest = missed_walls & arc_near
    near_miss = rest & within_one_cell(within_one_cell(occupied))
    walls["arc_outvoted"] = int(np.count_nonzero(rest & ~near_miss & (p_near <= 0.5)))
    walls["arc_weak"] = int(np.count_nonzero(rest & ~near_miss & (p_near > 0.5)))
    walls["near_miss"] = int(np.count_nonzero(near_miss))
    seen_free = observed & (t == TruthLabel.FREE)
    missed_free = seen_free & ~empty
    free: dict[str, int] = {}
    no_beam = missed_free & (counts["reach"] == 0)
    free["no_beam"] = int(np.count_nonzero(no_beam))
    free["  no_echo_only"] = int(np.count_nonzero(no_beam & (counts["no_echo"] > 0)))
    cut = missed_free & (counts["reach"] > 0) & (counts["confined"] == 0)
    free["circle_cut"] = int(np.count_nonzero(cut))
    inner = missed_free & (counts["confined"] > 0)
    free["labelled_occupied"] = int(np.count_nonzero(inner & occupied))
    free["weak"] = int(np.count_nonzero(inner & ~occupied & (p <= 0.5)))
    free["contradicted"] = int(np.count_nonzero(inner & ~occupied & (p > 0.5)))
    band = seen_free & within_one_cell(t == TruthLabel.OCCUPIED)  # in front of the walls
    metrics_band = {"band_of_free": _share(band, seen_free), "band_empty": _share(band & empty, band),
                    "away_free_coverage": _share(seen_free & ~band & empty, seen_free & ~band),
                    "band_missed_of_free": _share(band & ~empty, seen_free)}
    sonar_free, sonar_walls = sonar_observable(world, sim, config, grid.shape,
                                               (grid.origin_x_m, grid.origin_y_m))
    sonar_walls &= t == TruthLabel.OCCUPIED
    sonar_free &= t == TruthLabel.FREE
    metrics = {**metrics,
               "sonar_occupied_recall": _share(sonar_walls & within_one_cell(occupied), sonar_walls),
               "sonar_free_coverage": _share(sonar_free & empty, sonar_free),
               "sonar_walls_of_seen": _share(sonar_walls & seen_walls, seen_walls),
               "sonar_free_of_seen": _share(sonar_free & seen_free, seen_free), **metrics_band}
    return {"metrics": metrics, "walls": walls, "walls_total": int(np.count_nonzero(seen_walls)),
            "free": free, "free_total": int(np.count_nonzero(seen_free))}


def _share(part: BoolGrid, whole: BoolGrid) -> float:
    return int(np.count_nonzero(part)) / max(int(np.count_nonzero(whole)), 1)


def _max_near(values: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """The largest value in each cell's 8-neighbourhood (itself included)."""
    padded = np.pad(values, 1, constant_values=-np.inf)
    h, w = values.shape
    return np.max([padded[1 + dj:1 + dj + h, 1 + di:1 + di + w] for dj in (-1, 0, 1)
                   for di in (-1, 0, 1)], axis=0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", action="append", choices=WORLDS)
    parser.add_argument("--config", type=Path)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    args = parser.parse_args()
    config = load_config(args.config, args.overrides)
    for name in args.world or WORLDS:
        found = diagnose(name, config)
        m = found["metrics"]
        assert isinstance(m, dict)
        print(f"== {name}: occupied_recall {m['occupied_recall']:.3f}  free_coverage "
              f"{m['free_coverage']:.3f}  leaks {m['leaks']}  behind "
              f"{m['emptiness_behind_walls']:.4f}")
        print(f"   sonar-observable: occupied_recall {m['sonar_occupied_recall']:.3f}  "
              f"free_coverage {m['sonar_free_coverage']:.3f}  (of the line-of-sight observed: "
              f"walls {m['sonar_walls_of_seen']:.3f}, free {m['sonar_free_of_seen']:.3f})")
        print(f"   band in front of the walls (free within one cell of a wall): "
              f"{m['band_of_free']:.1%} of the free, {m['band_empty']:.0%} of it empty, "
              f"{m['band_missed_of_free']:.1%} of the free missed there; away from the walls "
              f"free_coverage {m['away_free_coverage']:.3f}")
        for part in ("walls", "free"):
            total = found[f"{part}_total"]
            assert isinstance(total, int)
            breakdown = found[part]
            assert isinstance(breakdown, dict)
            missed = sum(v for k, v in breakdown.items() if not k.startswith(" "))
            print(f"  {part}: {total} observed, {missed} missed")
            for key, value in breakdown.items():
                print(f"    {key:<20} {value:>6}  {value / max(total, 1):6.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
