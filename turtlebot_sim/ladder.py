"""The sim-to-sim ladder: the same cases through worlds that each add one thing.

1. 2D, holonomic (the training world, `policy.runner.rollout.evaluate`);
2. 2D, the robot a unicycle moved by the adapter at the Waffle's v and omega limits, one update per
   model step (`UnicycleWorld` rung "unicycle");
3. the same with the wheel-speed limit, the wheel ramp and the PyBullet run's control period and
   adapter rate (rung "waffle");
4. PyBullet with true perception;
5. PyBullet with the tracker (sigma 0.05 m);
6. the tracker with the LDS-01's range and 10% missed detections;
7. the LDS-01 itself: 360 beams ray-cast against each pedestrian's two legs (occlusion, 3.5 m, the
   spec's range noise), the scan's person detector, then the same tracker (`policy.perception.sensor`).

Rung 6's range is 3.5 m in model units too: dynamic similarity scales time and speed, not length,
so a pedestrian 3.5 m away in PyBullet is 3.5 m away in the policy's world (what changes is that
the tracker runs once per model step, ~1 Hz real, where the LDS spins at 5 Hz).

`st2orl sim2sim` without --ladder runs rows like 1, 4 and 5 through the same machinery. PyBullet rows run in
`turtlebot_sim.workers` processes, all rows' cases in one queue; the 2D rows run meanwhile here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from policy.crowd.config import CrowdConfig
from policy.crowd.reward import SUCCESS
from policy.perception.centres import DetectorConfig
from policy.runner.rollout import evaluate
from policy.util.executor import LOCAL, Executor
from turtlebot_sim.episode import deploy_summary
from turtlebot_sim.kinematic import UnicycleWorld
from turtlebot_sim.workers import deploy_jobs, run_jobs
from turtlebot_sim.world import DeployConfig

LDS_RANGE = 3.5  # m, the LDS-01's reach (model metres = real metres under similarity)
LDS_MISS_PROB = 0.1  # rung 6's missed detections


@dataclass(frozen=True)
class Rung:
    label: str
    world: str  # 2d | unicycle | waffle | pybullet
    perception: str = "truth"  # pybullet rows
    detector: DetectorConfig | None = None  # None: the run's own (its --miss-prob and --max-range)

    def deploy(self, base: DeployConfig) -> DeployConfig:
        return base.replace(perception=self.perception, detector=self.detector or base.detector)


LADDER = (
    Rung("1 2D holonomic", "2d"),
    Rung("2 2D unicycle", "unicycle"),
    Rung("3 2D unicycle, wheels, control period", "waffle"),
    Rung("4 PyBullet + truth", "pybullet", "truth"),
    Rung("5 PyBullet + tracker", "pybullet", "tracker", DetectorConfig()),
    Rung(
        "6 PyBullet + tracker, 3.5 m, 10% missed",
        "pybullet",
        "tracker",
        DetectorConfig(miss_prob=LDS_MISS_PROB, max_range=LDS_RANGE),
    ),
    Rung("7 PyBullet + laser, detector, tracker", "pybullet", "laser"),
)


def evaluate_unicycle(
    policy,
    cfg: CrowdConfig,
    deploy: DeployConfig,
    rung: str,
    episodes: int,
    phase: str = "test",
    progress: bool = True,
    extra_config: dict | None = None,
    stop=None,
) -> dict:
    """`policy.runner.rollout.evaluate` with `UnicycleWorld`s: the same lock-step batches, so rungs 1 and 2
    differ only in how the robot moves."""
    extra = {**(extra_config or {}), "unicycle": rung, "deploy": deploy.to_dict()}
    world = lambda: UnicycleWorld(cfg, deploy, rung)  # noqa: E731
    return evaluate(policy, cfg, episodes, phase, progress=progress, extra_config=extra, stop=stop, world=world)


def run_rows(
    rows: Sequence[Rung],
    policy,
    cfg: CrowdConfig,
    base: DeployConfig,
    episodes: int,
    phase: str = "test",
    workers: int = 1,
    extra_config: dict | None = None,
    progress: bool = True,
    executor: Executor = LOCAL,
    cases: dict | None = None,
) -> dict:
    """{row label: metrics} for cases 0..episodes-1 of `phase` in every row's world; `cases`, when given,
    gets each PyBullet row's per-case results (episode, stats, frames), in case order."""
    pybullet = [r for r in rows if r.world == "pybullet"]
    jobs = [job for r in pybullet for job in deploy_jobs(r.deploy(base), episodes, phase)]

    def two_d(stop):
        out = {}
        for r in rows:
            if r.world == "2d":
                out[r.label] = evaluate(
                    policy, cfg, episodes, phase=phase, progress=progress, extra_config=extra_config, stop=stop
                )
            elif r.world != "pybullet":
                out[r.label] = evaluate_unicycle(
                    policy, cfg, base, r.world, episodes, phase, progress, extra_config, stop
                )
        return out

    desc = f"{policy.name} {cfg.scenario} pybullet"
    results, flat = run_jobs(
        jobs, policy, cfg, workers, desc=desc, progress=progress, meanwhile=two_d, executor=executor
    )
    for i, r in enumerate(pybullet):
        part = results[i * episodes : (i + 1) * episodes]
        flat[r.label] = deploy_summary(part, policy, cfg, r.deploy(base), extra_config)
        if cases is not None:
            cases[r.label] = part
    return {r.label: flat[r.label] for r in rows}


def rows_table(results: dict, first: str = "world") -> str:
    """Markdown table: one row per world, the paper's columns plus Disc overlap.

    Collision in 2D (rungs 1-3) is the 0.3 m model discs overlapping; in PyBullet it is body
    contact, and the Waffle is smaller than its disc. Disc overlap applies the 2D test in every
    world (in 2D it equals Collision), so the two definitions can be compared.
    """
    lines = [
        f"| {first} | Success | Collision | Timeout | Time (s) | Reward | Disc overlap |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, m in results.items():
        t = "-" if m["nav_time_s"] is None else f"{m['nav_time_s']:.2f}"
        overlap = (
            m["deploy"]["model_overlap_rate"] if "model_overlap_rate" in m.get("deploy", {}) else m["collision_rate"]
        )
        lines.append(
            f"| {label} | {m['success_rate']:.2f} | {m['collision_rate']:.2f} | {m['timeout_rate']:.2f} "
            f"| {t} | {m['reward_crowdnav_g0.99']:.3f} | {overlap:.2f} |"
        )
    return "\n".join(lines)


def flips(results: dict) -> dict:
    """Per row after the first: the case ids whose event differs from the first row's, as
    {"lost": succeeded there, not here; "gained": the reverse; "other": collision <-> timeout}."""
    labels = list(results)
    ref = {c["case"]: c["event"] for c in results[labels[0]]["cases"]}
    out = {}
    for label in labels[1:]:
        f = {"lost": [], "gained": [], "other": []}
        for c in results[label]["cases"]:
            was, now = ref[c["case"]], c["event"]
            if was != now:
                f["lost" if was == SUCCESS else "gained" if now == SUCCESS else "other"].append(c["case"])
        out[label] = f
    return out


def flip_lines(results: dict) -> list[str]:
    first = next(iter(results))
    lines = []
    for label, f in flips(results).items():
        parts = [f"{len(f[k])} {k} {f[k]}" for k in ("lost", "gained", "other") if f[k]]
        lines.append(f"{label} vs {first}: " + ("; ".join(parts) if parts else "no case flips"))
    return lines
