"""Tracker filters side by side on the 2D world's ORCA crowd, with no PyBullet.

The crowd is invisible to the robot (the paper's setting), so its trajectories do not depend on
the robot: replaying `CrowdWorld`'s humans through `detect` and `Tracker` with the harness's noise
stream (`default_rng([case seed, 1])`) and warm-up gives the tracker exactly the detections it
gets in `turtlebot_sim.world.BulletWorld`. Only the episode length (when the robot arrives)
depends on the robot; the table takes it from the ORCA robot in 2D. `--harness K` runs the first K
cases in PyBullet and prints the harness's RMSE beside the replay of the same episodes, which
checks that the proxy is faithful, and the ORCA robot's outcomes with each tracker.

Validation cases only (phase "val"): the filters are tuned here. The figures in
docs/deviations.md (Tracker) come from:

    nice -n 10 env OMP_NUM_THREADS=1 python scripts/bench/bench_tracker.py --start 30 --cases 70
    nice -n 10 env OMP_NUM_THREADS=1 python scripts/bench/bench_tracker.py --start 30 --cases 70 --oracle
    nice -n 10 env OMP_NUM_THREADS=1 python scripts/bench/bench_tracker.py --cases 30 --tune
    nice -n 10 env OMP_NUM_THREADS=1 python scripts/bench/bench_tracker.py --cases 100 --success-2d
    nice -n 10 env OMP_NUM_THREADS=1 python scripts/bench/bench_tracker.py --cases 100 --harness 100
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
from scipy.optimize import linear_sum_assignment

from policy.agents.orca import OrcaPolicy
from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.state import CrowdState
from policy.crowd.world import CrowdWorld
from policy.perception.centres import DetectorConfig, detect
from policy.perception.sensor import PERCEPTION_STREAM
from policy.perception.tracker import (
    IMMModel,
    KalmanModel,
    Tracker,
    TrackerConfig,
    initial_covariance,
    kinematic,
    tracking_errors,
)
from policy.runner.rollout import run_episodes

TARGET = (0.05, 0.15)  # m, m/s (model units): the tracker's target RMSE
BASE = "cv q=1 (deploy before)"


class _Variant(Tracker):
    """A Tracker with filters built here: designs the bench compares but TrackerConfig does not offer."""

    def __init__(self, num_slots, radius, config, make):
        super().__init__(num_slots, radius, config)
        self._kfs = [make(config) for _ in range(num_slots)]


def _cv_jump(sigma):
    return lambda c: KalmanModel(*kinematic(1, c.dt, sigma**2, "jump"), initial_covariance(c, 4), c.meas_sigma)


def _imm_white(q_cv, q_hi, order_hi, switch):
    """Textbook IMM: white-noise models, a Markov chain that stays in its model with 1 - switch."""

    def make(c):
        dim = 2 * order_hi + 2
        models = []
        for order, q in ((1, q_cv), (order_hi, q_hi)):
            F, Q = kinematic(order, c.dt, q)
            Fd, Qd = np.zeros((dim, dim)), np.zeros((dim, dim))  # cv in the ca layout: acceleration 0
            Fd[: len(F), : len(F)], Qd[: len(F), : len(F)] = F, Q
            P0 = initial_covariance(c, dim)
            P0[len(F) :, len(F) :] = 0.0
            models.append(KalmanModel(Fd, Qd, P0, c.meas_sigma))
        trans = np.array([[1 - switch, switch], [switch, 1 - switch]])
        return IMMModel(models, trans, [0.5, 0.5])

    return make


def _imm_jump(sigmas, trans, mu0):
    def make(c):
        models = [_cv_jump(s)(c) for s in sigmas]
        return IMMModel(models, np.asarray(trans), mu0)

    return make


def _imm_run_length(sigma_q, sigma_m, p, length):
    """Models 'manoeuvre now', 'quiet for 1, 2, ... length periods': keeps the estimates of a
    recent manoeuvre apart for `length` periods instead of mixing them at once."""
    n = length + 1
    trans = np.zeros((n, n))
    trans[:, 0] = p
    for m in range(n):
        trans[m, min(m + 1, length)] += 1 - p
    return _imm_jump((sigma_m,) + (sigma_q,) * length, trans, [p] + [(1 - p) / length] * length)


IMM = TrackerConfig(model="imm")
CANDIDATES = {  # name: a TrackerConfig, or a filter factory (config -> filter) for a bench-only design
    "cv q=0.1 (module default)": TrackerConfig(),
    "cv q=0.3": TrackerConfig(process_noise=0.3),
    BASE: TrackerConfig(process_noise=1.0),
    "cv q=3": TrackerConfig(process_noise=3.0),
    "cv jump 0.3 m/s": _cv_jump(0.3),
    "ca q=0.3": TrackerConfig(model="ca", process_noise=0.3),
    "ca q=1": TrackerConfig(model="ca", process_noise=1.0),
    "ca q=10": TrackerConfig(model="ca", process_noise=10.0),
    "imm white cv 0.01/cv 10, switch 0.05": _imm_white(0.01, 10.0, 1, 0.05),
    "imm white cv 0.01/ca 10, switch 0.1": _imm_white(0.01, 10.0, 2, 0.1),
    "imm jump 0.01/0.55, Markov switch 0.1": _imm_jump((0.01, 0.55), [[0.9, 0.1], [0.1, 0.9]], [0.5, 0.5]),
    "imm jump 0.01/0.55, run length 3": _imm_run_length(0.01, 0.55, 0.1, 3),
    "imm (model=imm: jump 0.01/0.55, p 0.1)": IMM,
}


def crowd_truth(cfg: CrowdConfig, seed: int, steps: int) -> np.ndarray:
    """(steps + 1, H, 4) [px, py, vx, vy] of the humans from reset, as BulletWorld replays them."""
    world = CrowdWorld(cfg)
    world.reset(seed)
    crowd = world.crowd
    out = [np.array([(*p, *v) for p, v in zip(crowd.pos, crowd.vel)])]
    for _ in range(steps):
        crowd.step(world.robot_pos, world.robot_vel)  # robot invisible: its state does not matter
        out.append(np.array([(*p, *v) for p, v in zip(crowd.pos, crowd.vel)]))
    return np.array(out)


def episode_steps_2d(cfg: CrowdConfig, seeds: list[int]) -> list[int]:
    pol = OrcaPolicy(cfg)
    eps = run_episodes([CrowdWorld(cfg) for _ in seeds], pol, seeds)
    return [ep.steps for ep in eps]


def make_tracker(cand, cfg: CrowdConfig) -> Tracker:
    if isinstance(cand, TrackerConfig):
        return Tracker(cfg.human_num, cfg.radius, cand)
    return _Variant(cfg.human_num, cfg.radius, TrackerConfig(), cand)


def replay(
    cand, cfg: CrowdConfig, truth: np.ndarray, seed: int, det: DetectorConfig = DetectorConfig()
) -> tuple[float, float, int, int, float, int]:
    """What BulletWorld's tracker perception sums over one episode: (sq pos, sq vel, matched,
    false tracks), plus the wall seconds in Tracker.update and the number of updates."""
    rng = np.random.default_rng([seed, PERCEPTION_STREAM])
    trk = make_tracker(cand, cfg)
    tcfg = trk.config
    robot, goal = np.array([0.0, -cfg.circle_radius]), np.array([0.0, cfg.circle_radius])
    for _ in range(tcfg.confirm - 1):  # BulletWorld's warm-up on the still crowd
        trk.update(detect(truth[0, :, :2], robot, det, rng), robot, goal)
    sq_p = sq_v = 0.0
    n = false = 0
    t_upd = 0.0
    for state in truth:
        z = detect(state[:, :2], robot, det, rng)
        t0 = time.perf_counter()
        est = trk.update(z, robot, goal)
        t_upd += time.perf_counter() - t0
        pe, ve = tracking_errors(est, state, trk.live)
        ok = ~np.isnan(pe)
        sq_p += float(np.sum(pe[ok] ** 2))
        sq_v += float(np.sum(ve[ok] ** 2))
        n += int(ok.sum())
        false += int((~ok).sum())
    return sq_p, sq_v, n, false, t_upd, len(truth)


def rmse(parts) -> tuple[float, float, float]:
    sq_p, sq_v, n, false = (sum(x[i] for x in parts) for i in range(4))
    return float(np.sqrt(sq_p / n)), float(np.sqrt(sq_v / n)), false / (n + false)


def evaluate(cand, cfgs: dict, truths: dict, seeds: list[int]) -> dict:
    """Per scenario and over both: (pos RMSE, vel RMSE, false-track share)."""
    out, every = {}, []
    for sc, cfg in cfgs.items():
        parts = [replay(cand, cfg, tr, s) for tr, s in zip(truths[sc], seeds)]
        out[sc] = rmse(parts)
        every += parts
    out["all"] = rmse(every)
    return out


def update_cost(cand, base, cfg: CrowdConfig, truth: np.ndarray, seed: int, repeats: int = 7) -> tuple[float, float]:
    """(us per Tracker.update, all humans, ratio to `base`) on one case: replays of the candidate and
    the base alternate and each keeps its fastest, so that the machine's other load counts least."""
    cand_s, base_s = [], []
    for _ in range(repeats):
        cand_s.append(replay(cand, cfg, truth, seed)[4] / len(truth))
        base_s.append(replay(base, cfg, truth, seed)[4] / len(truth))
    return min(cand_s) * 1e6, min(cand_s) / min(base_s)


def bench(candidates: dict, cfgs: dict, truths: dict, seeds: list[int]) -> None:
    cols = [*cfgs, "all"]
    head = (
        f"{'filter':38s}"
        + "".join(f" | {c + ' m':>11s} {'m/s':>5s}" for c in cols)
        + f" | {'us/update':>9s} {'x base':>6s}"
    )
    print(head)
    print("-" * len(head))
    timed = ("complex", 0)  # the case the update cost is measured on (9 humans)
    cost_args = (cfgs[timed[0]], truths[timed[0]][timed[1]], seeds[timed[1]])
    for name, cand in candidates.items():
        r = evaluate(cand, cfgs, truths, seeds)
        us, ratio = update_cost(cand, candidates[BASE], *cost_args)
        ok = "  meets target" if r["all"][0] <= TARGET[0] and r["all"][1] <= TARGET[1] else ""
        print(
            f"{name:38s}"
            + "".join(f" | {r[c][0]:11.4f} {r[c][1]:5.3f}" for c in cols)
            + f" | {us:9.0f} {ratio:6.2f}{ok}",
            flush=True,
        )
    print(
        f"us/update: the fastest of 7 replays of {timed[0]} case {seeds[timed[1]]}, one update = all "
        "humans; x base: against the row marked 'deploy before', replayed in turn with it"
    )


def tune(cfgs: dict, truths: dict, seeds: list[int]) -> None:
    """Grid over the imm parameters; score = mean of pos / 0.05 m and vel / 0.15 m/s (both count:
    the position ratio, the larger, barely moves over the grid)."""
    print("imm_jump_sigma, imm_manoeuvre_prob: pos m, vel m/s, score")
    rows = []
    # A first, wider grid on cases 0-49 also had manoeuvre stds 0.4 m/s (0.061-0.063 m) and 1.0 m/s
    # (0.171-0.174 m/s).
    for quiet in (0.01, 0.03, 0.05):
        for man in (0.55, 0.7):
            for prob in (0.05, 0.1, 0.2):
                r = evaluate(
                    TrackerConfig(model="imm", imm_jump_sigma=(quiet, man), imm_manoeuvre_prob=prob),
                    cfgs,
                    truths,
                    seeds,
                )["all"]
                rows.append(((r[0] / TARGET[0] + r[1] / TARGET[1]) / 2, quiet, man, prob, r))
                print(f"({quiet}, {man}), {prob}: {r[0]:.4f} {r[1]:.3f} {rows[-1][0]:.3f}", flush=True)
    best = min(rows)
    print(
        f"best: imm_jump_sigma=({best[1]}, {best[2]}), imm_manoeuvre_prob={best[3]}: "
        f"{best[4][0]:.4f} m, {best[4][1]:.3f} m/s"
    )


def oracle(cfgs: dict, truths: dict, seeds: list[int]) -> None:
    """What a filter that knew more would reach: one KF per human (no association), told at each
    step how far the human's velocity jumped (variance |dv|^2 / 2 per axis: size, not direction),
    or the jump itself (covariance dv dv^T). Not a strict bound, a reference for the noise floor.
    The first row, the deploy filter given each human's detections by identity, shows what the
    association costs."""
    sigma, dt = DetectorConfig().sigma, cfgs["simple"].dt
    F, _ = kinematic(1, dt, 1.0)
    g = F[:, 2:]  # a velocity jump at the start of the step, carried through it
    H, R = np.eye(2, 4), sigma**2 * np.eye(2)
    print("\nreference (one KF per human, no association), pos m, vel m/s:")
    _, Q_cv = kinematic(1, dt, CANDIDATES[BASE].process_noise)
    for name, told in (
        ("cv q=1, no association", None),
        ("oracle: knows each jump's size", "size"),
        ("oracle: knows each jump's vector", "vector"),
    ):
        row, sq, n = f"{name:38s}", np.zeros(2), 0
        for sc in cfgs:
            sq_sc, n_sc = np.zeros(2), 0
            for truth, seed in zip(truths[sc], seeds):
                rng = np.random.default_rng([seed, PERCEPTION_STREAM])
                dv = np.diff(truth[:, :, 2:], axis=0)
                for h in range(truth.shape[1]):
                    x, P = np.zeros(4), initial_covariance(TrackerConfig(), 4)
                    x[:2] = truth[0, h, :2] + rng.normal(0.0, sigma, 2)
                    for k in range(-1, len(truth)):  # after the birth, one warm-up update on the still crowd
                        if told is None:
                            Q = Q_cv
                        else:
                            d = dv[k - 1, h] if k > 0 else np.zeros(2)
                            Qv = np.outer(d, d) if told == "vector" else (d @ d / 2) * np.eye(2)
                            Q = g @ (Qv + 1e-12 * np.eye(2)) @ g.T
                        x, P = F @ x, F @ P @ F.T + Q
                        z = truth[max(k, 0), h, :2] + rng.normal(0.0, sigma, 2)
                        K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
                        x, P = x + K @ (z - H @ x), (np.eye(4) - K @ H) @ P
                        if k >= 0:
                            sq_sc += [np.sum((x[:2] - truth[k, h, :2]) ** 2), np.sum((x[2:] - truth[k, h, 2:]) ** 2)]
                            n_sc += 1
            row += f" | {np.sqrt(sq_sc[0] / n_sc):11.4f} {np.sqrt(sq_sc[1] / n_sc):5.3f}"
            sq, n = sq + sq_sc, n + n_sc
        print(row + f" | {np.sqrt(sq[0] / n):11.4f} {np.sqrt(sq[1] / n):5.3f}", flush=True)


def orca_2d(cfg: CrowdConfig, cand, seed: int, use: str = "both") -> str:
    """One 2D episode of the ORCA robot seeing the humans through the tracker (no PyBullet, no
    unicycle): its event. use: "both" (the tracker's rows), "vel" (true positions, the tracker's
    velocities), "late" (truth for the first 4 steps, while the crowd sets off, then the tracker)."""
    world, pol = CrowdWorld(cfg), OrcaPolicy(cfg)
    state = world.reset(seed)
    rng = np.random.default_rng([seed, PERCEPTION_STREAM])
    trk = make_tracker(cand, cfg)

    def perceive(st: CrowdState) -> CrowdState:
        est = trk.update(detect(st.humans[:, :2], st.robot[:2], DetectorConfig(), rng), st.robot[:2], st.robot[5:7])
        humans = st.humans.copy()
        live = np.flatnonzero(trk.live)
        rows, cols = linear_sum_assignment(np.linalg.norm(est[live, None, :2] - humans[None, :, :2], axis=2))
        seen = humans.copy()  # per true human; one without a live track keeps its true row
        seen[cols] = est[live[rows]]
        if use == "vel":
            humans[:, 2:4] = seen[:, 2:4]
        elif use == "both" or world.steps >= 4:
            humans = seen
        return CrowdState(st.robot, humans)

    for _ in range(trk.config.confirm - 1):
        perceive(state)
    obs = perceive(state)
    while True:
        res = world.step(pol.act(CrowdState(obs.robot[None], obs.humans[None]))[0])
        obs = perceive(world.state())
        if res.done:
            return res.event


def success_2d(cfgs: dict, seeds: list[int]) -> None:
    """ORCA's success in 2D with tracker perception: a fast proxy of the harness's tracker row."""
    rows = {
        "truth": None,
        BASE: CANDIDATES[BASE],
        "cv q=0.3": CANDIDATES["cv q=0.3"],
        "imm": IMM,
        "imm, true positions": (IMM, "vel"),
        "imm, truth for steps 0-3": (IMM, "late"),
    }
    print(f"\nORCA robot in 2D seeing the tracker, success on validation cases {seeds[0]}..{seeds[-1]}:")
    for name, row in rows.items():
        line = f"{name:30s}"
        for sc, cfg in cfgs.items():
            if row is None:
                eps = run_episodes([CrowdWorld(cfg) for _ in seeds], OrcaPolicy(cfg), seeds)
                won = [ep.event == "success" for ep in eps]
            else:
                cand, use = row if isinstance(row, tuple) else (row, "both")
                won = [orca_2d(cfg, cand, s, use) == "success" for s in seeds]
            line += f" | {sc} {np.mean(won):.2f}"
        print(line, flush=True)


def harness(candidates: dict, cfgs: dict, seeds: list[int]) -> None:
    """PyBullet runs of the ORCA robot with each tracker (None: true perception): outcomes, and the
    harness's tracker RMSE against the offline replay of the same cases and episode lengths."""
    from turtlebot_sim.episode import run_episode  # pybullet only here
    from turtlebot_sim.world import BulletWorld, DeployConfig

    print(
        f"\nPyBullet, similarity speed mode, ORCA robot, validation cases {seeds[0]}..{seeds[-1]}. "
        "flips: cases won / lost against the first row. RMSE m, m/s: harness | offline replay of the "
        "harness's episode lengths | offline, 2D episode lengths"
    )
    first = {}
    for sc, cfg in cfgs.items():
        pol = OrcaPolicy(cfg)
        steps2d = episode_steps_2d(cfg, seeds)
        for name, tcfg in candidates.items():
            deploy = (
                DeployConfig(perception="truth") if tcfg is None else DeployConfig(perception="tracker", tracker=tcfg)
            )
            hp, events, overlap, off, off2d, wall = [], [], [], [], [], 0.0
            with BulletWorld(cfg, deploy) as world:
                for i, seed in enumerate(seeds):
                    ep, st = run_episode(world, pol, seed - case_seed("val", 0), phase="val")
                    wall += st.wall_time_s
                    events.append(ep.event)
                    overlap.append(st.model_overlap)
                    if tcfg is not None:
                        hp.append((st.track_sq_pos, st.track_sq_vel, st.track_n, st.false_tracks))
                        off.append(replay(tcfg, cfg, crowd_truth(cfg, seed, ep.steps), seed))
                        off2d.append(replay(tcfg, cfg, crowd_truth(cfg, seed, steps2d[i]), seed))
            won = np.array([e == "success" for e in events])
            ref = first.setdefault(sc, won)
            line = (
                f"{name:30s} {sc:8s} success {won.mean():.3f} (flips +{int((won & ~ref).sum())} "
                f"-{int((~won & ref).sum())}), contact {events.count('collision')}, "
                f"disc overlap {sum(overlap)}"
            )
            if tcfg is not None:
                a, b, c = rmse(hp), rmse(off), rmse(off2d)
                line += f" | {a[0]:.4f} {a[1]:.3f} | {b[0]:.4f} {b[1]:.3f} | {c[0]:.4f} {c[1]:.3f}"
            print(line + f" | {wall / len(seeds):.1f} s/case", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=50, help="validation cases per scenario")
    ap.add_argument("--start", type=int, default=0, help="first validation case")
    ap.add_argument("--tune", action="store_true", help="grid over the imm parameters instead of the table")
    ap.add_argument(
        "--oracle",
        action="store_true",
        help="the reference filters that know each human's velocity jumps, instead of the table",
    )
    ap.add_argument(
        "--success-2d", action="store_true", help="instead of the table: ORCA's success in 2D with tracker perception"
    )
    ap.add_argument(
        "--harness",
        type=int,
        default=0,
        help="instead of the table: the first K of the cases in PyBullet, true perception "
        "and the trackers before and after",
    )
    args = ap.parse_args()
    seeds = [case_seed("val", i) for i in range(args.start, args.start + args.cases)]
    cfgs = {sc: CrowdConfig(scenario=sc) for sc in ("simple", "complex")}
    print(
        f"validation cases {args.start}..{args.start + args.cases - 1} per scenario, ORCA robot, "
        f"sigma {DetectorConfig().sigma} m; RMSE in model units; target <= {TARGET[0]} m, {TARGET[1]} m/s; "
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}"
    )
    steps = {sc: episode_steps_2d(cfg, seeds) for sc, cfg in cfgs.items()}
    truths = {sc: [crowd_truth(cfg, s, n) for s, n in zip(seeds, steps[sc])] for sc, cfg in cfgs.items()}
    if args.harness:
        harness(
            {"truth": None, BASE: CANDIDATES[BASE], "cv q=0.3": CANDIDATES["cv q=0.3"], "imm (model=imm)": IMM},
            cfgs,
            seeds[: args.harness],
        )
    elif args.tune:
        tune(cfgs, truths, seeds)
    elif args.oracle:
        oracle(cfgs, truths, seeds)
    elif args.success_2d:
        success_2d(cfgs, seeds)
    else:
        bench(CANDIDATES, cfgs, truths, seeds)


if __name__ == "__main__":
    main()
