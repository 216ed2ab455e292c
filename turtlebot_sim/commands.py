"""`st2orl deploy` and `st2orl sim2sim`: the PyBullet harness's commands.

Every input is checked before the first episode (URDF, video and JSON paths, camera, policy), so a
mistake costs milliseconds and one line on stderr, not a rollout.
"""

from __future__ import annotations

# No module-level import of pybullet (via turtlebot_sim.world): building the `st2orl` parser must
# stay cheap for every other command. DeployConfig validates --perception and --speed-mode.
from policy.cli_args import add_world_args, check_count, count, make_run_policy, scenario_config
from policy.crowd.config import SEED_CAPACITY
from policy.errors import UserError
from turtlebot_sim.options import CAMERA_NAMES, PERCEPTIONS, SPEED_MODES


def _import_pybullet_quietly():
    """pybullet prints its build time on import; keep the output for results and one-line errors."""
    import os
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    null = os.open(os.devnull, os.O_WRONLY)
    saved = [os.dup(1), os.dup(2)]
    os.dup2(null, 1)
    os.dup2(null, 2)
    try:
        import pybullet  # noqa: F401
    finally:
        for fd, copy in zip((1, 2), saved):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(null)


def _add_deploy_args(p):
    add_world_args(p, query_env=False)
    p.add_argument("--episodes", type=count, default=500, help="test cases 0..N-1")
    p.add_argument("--json", help="write the metrics here")
    p.add_argument("--speed-mode", choices=SPEED_MODES, default="similarity",
                   help="similarity: crowd slowed by k = 0.26 / v_pref; real: 1 m/s humans")
    p.add_argument("--miss-prob", type=float, default=0.0, help="tracker perception: detection miss probability")
    p.add_argument("--max-range", type=float, default=None, help="tracker perception: detection range, m "
                                                                   "(the LDS reaches 3.5)")
    p.add_argument("--urdf", default=None, help="robot URDF (default: the packaged turtlebot3_waffle.urdf)")


def _deploy_config(args, perception: str, camera: str = "topdown", width: int = 640, height: int = 480,
                   frames_per_step: int = 1, overlay: bool = True):
    from turtlebot_sim.camera import CameraConfig
    from turtlebot_sim.tracker import DetectorConfig
    from turtlebot_sim.world import DeployConfig

    return DeployConfig(perception=perception, speed_mode=args.speed_mode,
                        detector=DetectorConfig(miss_prob=args.miss_prob, max_range=args.max_range),
                        camera=CameraConfig(name=camera, width=width, height=height),
                        frames_per_step=frames_per_step, overlay=overlay, urdf_path=args.urdf)


def _setup(args):
    """Validate everything common to both commands; returns (cfg, policy, extra config)."""
    from policy.io import check_output
    from turtlebot_sim.bodies import WAFFLE_URDF, check_urdf

    check_count("--episodes", args.episodes, 1, SEED_CAPACITY["test"])
    if args.json:
        check_output(args.json, (".json",))
    check_urdf(WAFFLE_URDF if args.urdf is None else args.urdf)
    cfg = scenario_config(args)
    return (cfg, *make_run_policy(args, cfg))


def _deploy_line(d: dict) -> str:
    rmse = ("-" if d["tracker_rmse_pos_m"] is None
            else f"{d['tracker_rmse_pos_m']:.3f} m / {d['tracker_rmse_vel_mps']:.3f} m/s")
    split = ", ".join(f"{name} {frac:.0%}" for name, frac in d["time_split"].items() if (frac or 0) >= 0.005)
    return (f"pybullet+{d['perception']} ({d['speed_mode']}, k={d['k']:.4f}): path {d['path_length_all_m']:.2f} m, "
            f"tracker RMSE {rmse}, {d['real_time_factor']:.1f}x real time ({split})")


def cmd_deploy(args):
    _import_pybullet_quietly()
    from policy.io import replacing, write_json
    from policy.metrics import table_header, table_row
    from turtlebot_sim.episode import evaluate_deploy
    from policy.video import check_writable

    if args.video:
        check_writable(args.video)
    notes = replacing(args.video), replacing(args.json)
    if args.h264 and (args.width % 2 or args.height % 2):
        raise UserError(f"--h264 needs an even --width and --height, got {args.width}x{args.height}")
    deploy = _deploy_config(args, args.perception, args.camera, args.width, args.height,
                            args.frames_per_step, not args.no_overlay)
    cfg, policy, extra = _setup(args)
    m = evaluate_deploy(policy, cfg, deploy, args.episodes, video=args.video, h264=args.h264,
                        extra_config=extra)
    print(table_header())
    print(table_row(m))
    print(_deploy_line(m["deploy"]))
    if args.video:
        v = m["deploy"]["video"]
        print(f"{v['frames']} frames of case 0 at {v['fps']:g} fps (model time) -> {args.video}{notes[0]}")
    if args.json:
        write_json(args.json, m)
        print(f"metrics -> {args.json}{notes[1]}")


SIM2SIM_ROWS = (("2D", None), ("PyBullet + truth", "truth"), ("PyBullet + tracker", "tracker"))


def sim2sim_table(results: dict) -> str:
    """Markdown table: one row per world, the paper's columns plus Disc overlap.

    Collision in 2D is the 0.3 m model discs overlapping; in PyBullet it is body contact, and the
    Waffle is smaller than its disc. Disc overlap applies the 2D test in every world (in 2D it
    equals Collision), so the two definitions can be compared.
    """
    lines = ["| world | Success | Collision | Timeout | Time (s) | Reward | Disc overlap |",
             "|---|---|---|---|---|---|---|"]
    for label, _ in SIM2SIM_ROWS:
        m = results[label]
        t = "-" if m["nav_time_s"] is None else f"{m['nav_time_s']:.2f}"
        overlap = m["deploy"]["model_overlap_rate"] if "deploy" in m else m["collision_rate"]
        lines.append(f"| {label} | {m['success_rate']:.2f} | {m['collision_rate']:.2f} | {m['timeout_rate']:.2f} "
                     f"| {t} | {m['reward_crowdnav_g0.99']:.3f} | {overlap:.2f} |")
    return "\n".join(lines)


def cmd_sim2sim(args):
    _import_pybullet_quietly()
    from policy.io import replacing, write_json
    from policy.rollout import evaluate
    from turtlebot_sim.episode import evaluate_deploy

    deploys = {label: _deploy_config(args, perception) for label, perception in SIM2SIM_ROWS if perception}
    cfg, policy, extra = _setup(args)
    note = replacing(args.json)
    results = {}
    for label, perception in SIM2SIM_ROWS:
        if perception is None:
            results[label] = evaluate(policy, cfg, args.episodes, extra_config=extra)
        else:
            results[label] = evaluate_deploy(policy, cfg, deploys[label], args.episodes, extra_config=extra)
    print(f"{policy.name}, {cfg.scenario}, test cases 0..{args.episodes - 1}, speed mode {args.speed_mode}")
    print(sim2sim_table(results))
    for label, perception in SIM2SIM_ROWS[1:]:
        print(_deploy_line(results[label]["deploy"]))
    if args.json:
        write_json(args.json, {"policy": policy.name, "scenario": cfg.scenario, "episodes": args.episodes,
                               "speed_mode": args.speed_mode, "table": sim2sim_table(results),
                               "results": results})
        print(f"metrics -> {args.json}{note}")


def add_commands(sub):
    """Register the harness's subcommands on the `st2orl` subparsers."""
    p = sub.add_parser("deploy", help="run a policy on the PyBullet TurtleBot3 Waffle (headless)")
    _add_deploy_args(p)
    p.add_argument("--perception", choices=PERCEPTIONS, default="truth",
                   help="truth: true pedestrian states; tracker: noisy detections through the Kalman tracker")
    p.add_argument("--video", help="MP4 of the first episode (test case 0)")
    p.add_argument("--camera", choices=CAMERA_NAMES, default="topdown", help="video viewpoint")
    p.add_argument("--width", type=int, default=640, help="video width, pixels")
    p.add_argument("--height", type=int, default=480, help="video height, pixels")
    p.add_argument("--frames-per-step", type=int, default=1,
                   help="video frames per model step (the video plays in model time: fps = this / dt)")
    p.add_argument("--no-overlay", action="store_true", help="no time/event/distance text on the video")
    p.add_argument("--h264", action="store_true", help="browser-playable H.264 instead of mp4v")
    p.set_defaults(func=cmd_deploy)

    p = sub.add_parser("sim2sim", help="the same test cases in 2D, PyBullet + truth and PyBullet + tracker")
    _add_deploy_args(p)
    p.set_defaults(func=cmd_sim2sim)

