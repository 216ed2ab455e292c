"""How well the scan detector finds people: precision, recall and centre error on validation cases.

    .venv/bin/python scripts/research/detector_quality.py [--scenario simple|complex|both] [--cases 50]
                                                 [--json results/detector_quality.json]
    .venv/bin/python scripts/research/detector_quality.py --table     # the tables of --json, no rollouts

The 2D world, validation cases 0..N-1 (seeds `case_seed("val", i)`), the ORCA robot driving (it sees the truth: the
detections drive nothing, so every row below sees the same scenes). At every step, the start included, the humans'
shins come from laser.py's `Gait`, the LDS-01 scan is cast from base_scan (`scan_pose`: 0.064 m behind the robot's
centre) and `detect_people` turns it into people. The robot's heading (the scan's yaw) is its velocity's direction,
the last one while it stands still, towards its goal at the start: a holonomic disc has none, a real robot faces
where it drives. Detections are matched to the true humans by the Hungarian algorithm on centre distance, gated at
0.5 m. Distances are from base_scan.

- precision: matched / detections, binned by the detection's own distance (what the robot would see);
- recall and median centre error (of the matched): by the human's true distance (0-1, 1-2, 2-3, 3-3.5, >3.5 m) and
  by its occlusion: the fraction of its own beams (those that hit it in a noise-free scan of it alone, its own shins
  hiding each other included) that hit something else in the full scan; bins 0, (0, 0.5], (0.5, 1), 1 (wholly
  hidden), and "no beams" (nothing of it within the laser's reach).

Rows: bodies = the two shins ("legs") or the 0.3 m disc ("disc"), with and without the spec's range noise (the
noise from its own stream per case and body), by the shipped fit ("edges"), and the legs also by the free
Gauss-Newton fit ("points") on the same scans. Then the detector's time per scan: the fastest of 15 calls on each
of the first 200 scans (this machine's other load removed as far as one can), and the mean during the run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from policy.agents.make import make_policy
from policy.crowd.config import SCENARIOS, CrowdConfig, case_seed
from policy.crowd.world import CrowdWorld
from policy.perception.detector import FITS, ScanDetectorConfig, detect_people
from policy.perception.laser import BODIES, Gait, LaserConfig, LegConfig, cast, circles, measure, scan_pose
from policy.runner.rollout import batch_states
from policy.util.io import write_json

GATE = 0.5  # m: a detection farther than this from its matched human is a false positive (and a miss)
DISTANCE_BINS = ((0.0, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 3.5), (3.5, math.inf))
OCCLUSION_BINS = ("0", "(0, 0.5]", "(0.5, 1)", "1", "no beams")
# (body, noise, fit): the detector as shipped (fit "edges") on both bodies, and the free Gauss-Newton fit ("points")
# on the legs beside it, on the same scans
ROWS = [(body, noise, "edges") for body in BODIES for noise in (False, True)] + [
    ("legs", noise, "points") for noise in (False, True)
]
TIMED_SCANS = 200  # per body and scenario
NOISE_STREAM = 31  # the scans' range noise: stream (case seed, 31, body), apart from the crowd's own draws
FAR = 1e6  # m: where the other bodies go in a scan of one human alone
NO_DRAWS = np.random.default_rng(0)  # measure() without noise draws nothing from it


def noiseless(laser: LaserConfig) -> LaserConfig:
    """The same laser without range noise: only its reach."""
    return dataclasses.replace(laser, noise=False)


def row_name(body: str, noise: bool, fit: str) -> str:
    return f"{body}, {'noise' if noise else 'no noise'}" + ("" if fit == "edges" else f", fit {fit}")


def bin_label(lo: float, hi: float) -> str:
    return f"{lo:g}-{hi:g} m" if math.isfinite(hi) else f">{lo:g} m"


def distance_bin(d: float) -> str:
    return next(bin_label(lo, hi) for lo, hi in DISTANCE_BINS if lo <= d < hi)


def occlusion_bin(own: int, seen: int) -> str:
    if own == 0:
        return "no beams"
    hidden = 1 - seen / own
    return "0" if hidden == 0 else "1" if hidden == 1 else "(0, 0.5]" if hidden <= 0.5 else "(0.5, 1)"


class Tally:
    """Counts and errors of one row, overall and per bin."""

    def __init__(self):
        self.bins: dict[str, dict[str, dict[str, list]]] = {"overall": {}, "distance": {}, "occlusion": {}}

    def _cell(self, group: str, key: str) -> dict:
        return self.bins[group].setdefault(key, {"humans": 0, "found": 0, "errors": [], "detections": 0, "hits": 0})

    def human(self, distance: str, occlusion: str, error: float | None) -> None:
        for group, key in (("overall", "all"), ("distance", distance), ("occlusion", occlusion)):
            cell = self._cell(group, key)
            cell["humans"] += 1
            if error is not None:
                cell["found"] += 1
                cell["errors"].append(error)

    def detection(self, distance: str, hit: bool) -> None:
        for group, key in (("overall", "all"), ("distance", distance)):
            cell = self._cell(group, key)
            cell["detections"] += 1
            cell["hits"] += hit

    def summary(self) -> dict:
        def one(c: dict, precision: bool) -> dict:
            e = np.asarray(c["errors"])
            out = {"humans": c["humans"], "recall": c["found"] / c["humans"] if c["humans"] else None}
            if precision:  # detections have a distance, not an occlusion
                out["detections"] = c["detections"]
                out["precision"] = c["hits"] / c["detections"] if c["detections"] else None
            out["error_mean_m"] = float(e.mean()) if e.size else None
            out["error_median_m"] = float(np.median(e)) if e.size else None
            return out

        order = {"distance": [bin_label(lo, hi) for lo, hi in DISTANCE_BINS], "occlusion": OCCLUSION_BINS}
        out = {"overall": one(self._cell("overall", "all"), True)}
        for group in ("distance", "occlusion"):
            cells = self.bins[group]
            out[f"by_{group}"] = {k: one(cells[k], group == "distance") for k in order[group] if k in cells}
        return out


def occlusions(robot: np.ndarray, yaw: float, centres, radii, owner, full: np.ndarray, laser: LaserConfig) -> list[str]:
    """Each human's occlusion bin: its own beams alone (noise-free, within reach) vs the full noise-free scan."""
    humans = int(owner.max()) + 1
    alone = np.where(owner[None, :, None] == np.arange(humans)[:, None, None], centres[None], FAR)  # (H, C, 2)
    ranges = cast(np.broadcast_to(robot, (humans, 2)), np.full(humans, yaw), alone, radii, laser.beams)
    ranges = measure(ranges, noiseless(laser), NO_DRAWS)
    own = np.isfinite(ranges)
    seen = own & np.isclose(full[None], ranges, rtol=0.0, atol=1e-9)  # the same circle's return, to rounding
    return [occlusion_bin(int(o), int(s)) for o, s in zip(own.sum(axis=1), seen.sum(axis=1))]


def match(truth: np.ndarray, xy: np.ndarray) -> dict[int, tuple[int, float]]:
    """human -> (detection, distance) of the Hungarian matching on centre distance, pairs within the gate."""
    if len(xy) == 0:
        return {}
    d = np.hypot(truth[:, None, 0] - xy[None, :, 0], truth[:, None, 1] - xy[None, :, 1])
    rows, cols = linear_sum_assignment(d)
    return {int(h): (int(k), float(d[h, k])) for h, k in zip(rows, cols) if d[h, k] <= GATE}


def run_scenario(scenario: str, cases: int, laser: LaserConfig) -> tuple[dict, dict]:
    crowd = CrowdConfig(scenario=scenario)
    world, policy = CrowdWorld(crowd), make_policy("orca", crowd)
    tallies = {row: Tally() for row in ROWS}
    detectors = {fit: ScanDetectorConfig(fit=fit) for fit in FITS}
    timing = {(body, fit): [] for body, _, fit in ROWS}
    kept = {body: [] for body in BODIES}  # the first noisy scans and their poses, timed again by `time_detector`
    steps, leg = 0, LegConfig()
    for case in range(cases):
        seed = case_seed("val", case)
        state = world.reset(seed)
        policy.reset(1)
        policy.attach([world])
        gait = Gait(crowd.human_num, leg)
        legs = gait.reset(state.humans)
        noise_streams = {body: np.random.default_rng([seed, NOISE_STREAM, i]) for i, body in enumerate(BODIES)}
        yaw = world.goal_heading()
        while True:
            if np.hypot(*state.robot[2:4]) > 1e-6:
                yaw = math.atan2(state.robot[3], state.robot[2])
            sx, sy, _ = scan_pose(state.robot[0], state.robot[1], yaw)
            origin, pose = np.array([sx, sy]), (sx, sy, yaw)
            truth = state.humans[:, :2]
            distance = [distance_bin(d) for d in np.hypot(*(truth - origin).T)]
            for body in BODIES:
                centres, radii = circles(state.humans, legs, dataclasses.replace(laser, body=body), leg)
                owner = np.repeat(np.arange(len(truth)), len(centres) // len(truth))
                raw = cast(origin, np.float64(yaw), centres, radii, laser.beams)
                clean = measure(raw, noiseless(laser), NO_DRAWS)
                noisy = measure(raw, laser, noise_streams[body])
                occluded = occlusions(origin, yaw, centres, radii, owner, clean, laser)
                if len(kept[body]) < TIMED_SCANS:
                    kept[body].append((noisy, pose))
                for row in ROWS:
                    if row[0] != body:
                        continue
                    t0 = time.perf_counter()
                    xy, _ = detect_people(noisy if row[1] else clean, pose, detectors[row[2]], body)
                    timing[body, row[2]].append(time.perf_counter() - t0)
                    found = match(truth, xy)
                    hits = {k for k, _ in found.values()}
                    for h in range(len(truth)):
                        tallies[row].human(distance[h], occluded[h], found[h][1] if h in found else None)
                    for k, p in enumerate(xy):
                        tallies[row].detection(distance_bin(float(np.hypot(*(p - origin)))), k in hits)
            steps += 1
            result = world.step(policy.act(batch_states([state]), None)[0])
            state = world.state()
            if result.done:
                break
            legs = gait.step(state.humans, crowd.dt)
    per_scan = {f"{body}, {fit}": float(np.mean(t)) * 1e6 for (body, fit), t in timing.items()}
    info = {"steps": steps, "humans": crowd.human_num, "us_per_scan": per_scan, "timed": time_detector(kept)}
    return {row_name(*row): t.summary() for row, t in tallies.items()}, info


def time_detector(kept: dict, repeats: int = 15) -> dict:
    """The detector's time on each kept scan, the fastest of `repeats` calls (the machine's other load removed as
    far as one can), averaged over the scans; beside it the fastest np.abs on 360 floats, this machine's unit."""
    x, unit = np.random.default_rng(0).random(360), math.inf
    for _ in range(2000):
        t0 = time.perf_counter()
        np.abs(x)
        unit = min(unit, time.perf_counter() - t0)
    out = {"np_abs_360_us": unit * 1e6, "scans": {body: len(scans) for body, scans in kept.items()}}
    for body, fit in {(body, fit) for body, _, fit in ROWS}:
        cfg, best = ScanDetectorConfig(fit=fit), []
        for ranges, pose in kept[body]:
            fastest = math.inf
            for _ in range(repeats):
                t0 = time.perf_counter()
                detect_people(ranges, pose, cfg, body)
                fastest = min(fastest, time.perf_counter() - t0)
            best.append(fastest)
        out[f"{body}, {fit}"] = {"us_mean": float(np.mean(best)) * 1e6, "us_p95": float(np.percentile(best, 95)) * 1e6}
    return out


def _cell(c: dict | None, precision: bool) -> str:
    if c is None:
        return "-"
    parts = ["-" if c["recall"] is None else f"{c['recall']:.3f}"]
    if precision:
        parts.append("-" if c.get("precision") is None else f"{c['precision']:.3f}")
    parts.append("-" if c["error_median_m"] is None else f"{100 * c['error_median_m']:.1f}")
    return " / ".join(parts)


def table(data: dict) -> None:
    """Markdown: per scenario, recall / precision / median centre error (cm) by distance, then recall / median
    error by occlusion (a detection has no occlusion, so no precision there), then the detector's time."""
    for scenario, rows in data["results"].items():
        n = data["steps"][scenario]
        for group, precision in (("distance", True), ("occlusion", False)):
            keys = [bin_label(lo, hi) for lo, hi in DISTANCE_BINS] if group == "distance" else list(OCCLUSION_BINS)
            what = "recall / precision / median error (cm)" if precision else "recall / median error (cm)"
            print(f"\n{scenario}, {n} scans, by {group}: {what}\n")
            print("| row | all | " + " | ".join(keys) + " |")
            print("|---|" + "---|" * (len(keys) + 1))
            for name, r in rows.items():
                cells = [_cell(r["overall"], precision)] + [_cell(r[f"by_{group}"].get(k), precision) for k in keys]
                print(f"| {name} | " + " | ".join(cells) + " |")
        timed = data["timed"][scenario]
        fits = {k: v for k, v in timed.items() if isinstance(v, dict) and "us_mean" in v}
        times = ", ".join(f"{k} {v['us_mean']:.0f} us (p95 {v['us_p95']:.0f})" for k, v in fits.items())
        print(
            f"\ndetector per scan ({data['humans'][scenario]} humans, fastest of 15 calls, mean over "
            f"{max(timed['scans'].values())} scans): {times}; np.abs on 360 floats {timed['np_abs_360_us']:.2f} us; "
            f"during the run: " + ", ".join(f"{k} {v:.0f} us" for k, v in data["us_per_scan"][scenario].items())
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="both", choices=[*sorted(SCENARIOS), "both"])
    ap.add_argument("--cases", type=int, default=50, help="validation cases 0..N-1")
    ap.add_argument("--json", default="results/detector_quality.json")
    ap.add_argument("--table", action="store_true", help="print the tables of --json and stop")
    args = ap.parse_args()
    if args.table:
        table(json.loads(Path(args.json).read_text()))
        return
    laser = LaserConfig()
    scenarios = sorted(SCENARIOS) if args.scenario == "both" else [args.scenario]
    out = {
        "command": f"python scripts/research/detector_quality.py --scenario {args.scenario} --cases {args.cases}",
        "phase": "val",
        "cases": args.cases,
        "gate_m": GATE,
        "heading": "the robot's velocity direction (the last one while still; at the start, towards its goal)",
        "detector": ScanDetectorConfig().to_dict(),
        "laser": laser.to_dict(),
        "legs": dataclasses.asdict(LegConfig()),
        "results": {},
        "steps": {},
        "us_per_scan": {},  # the detector's mean time per scan during the run (a shared machine's load included)
        "humans": {},
        "timed": {},  # `time_detector`: the fastest of 15 calls per scan, and the machine's unit op
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the start",
    }
    for scenario in scenarios:
        t0 = time.perf_counter()
        out["results"][scenario], info = run_scenario(scenario, args.cases, laser)
        out["steps"][scenario], out["us_per_scan"][scenario] = info["steps"], info["us_per_scan"]
        out["timed"][scenario], out["humans"][scenario] = info["timed"], info["humans"]
        print(f"{scenario}: {info['steps']} scans in {time.perf_counter() - t0:.0f} s")
        write_json(args.json, out)
    table(out)
    print(f"-> {args.json}")


if __name__ == "__main__":
    main()
