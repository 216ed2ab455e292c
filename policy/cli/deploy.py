"""`st2orl deploy`, `st2orl sim2sim` and `st2orl export`: the PyBullet harness's commands.

Every input is checked before the first episode (URDF, video and JSON paths, camera, policy), so a
mistake costs milliseconds and one line on stderr, not a rollout. Its imports are lazy, as every
command's (`policy.cli`): no module-level import of pybullet (via turtlebot_sim.world).
"""

from __future__ import annotations

import functools
import re
import sys
import time
from pathlib import Path

from policy.cli.args import (
    Parser,
    add_backend_args,
    add_case_args,
    add_detector_args,
    add_perception_arg,
    add_threads_arg,
    add_world_args,
    detector_config,
    detector_flags,
    executor,
    laser_config,
    make_run_policy,
    scenario_config,
    sensor_config,
)
from policy.cli.flags import add_settings, count, given
from policy.crowd.config import SCENARIOS, SEED_CAPACITY
from policy.util.errors import UserError, check_count
from policy.util.threads import usable_cores
from turtlebot_sim.options import CAMERA_NAMES, DEFAULT_OFFSET
from turtlebot_sim.quiet import import_pybullet_quietly


def _add_deploy_args(p):
    add_world_args(p, query_env=False)
    add_threads_arg(p)  # each worker process runs one thread
    add_case_args(p, "tuning the harness")
    p.add_argument(
        "--workers",
        type=count,
        default=1,
        help="processes for the PyBullet cases, one PyBullet client each (the episodes are the same for any number)",
    )
    add_backend_args(p)
    add_detector_args(p)
    p.add_argument("--urdf", default=None, help="robot URDF (default: the packaged turtlebot3_waffle.urdf)")
    import_pybullet_quietly()  # turtlebot_sim.world's: the harness's parsers are built when they run
    from turtlebot_sim.adapter import AdapterConfig
    from turtlebot_sim.world import DeployConfig

    g = p.add_argument_group("the robot's control (defaults: docs/deviations.md)")
    add_settings(g, DeployConfig)
    add_settings(g, AdapterConfig)


def _check_workers(args) -> None:
    check_count("--workers", args.workers, 1, usable_cores())  # more processes than cores only share them
    if 1 <= args.episodes < args.workers:
        print(
            f"st2orl {args.command}: --workers {args.workers}: {args.episodes} case(s), so {args.episodes} worker(s)",
            file=sys.stderr,
        )


def _deploy_config(
    args,
    perception: str,
    camera: str = "topdown",
    width: int = 640,
    height: int = 480,
    frames_per_step: int = 3,
    overlay: bool = True,
):
    from turtlebot_sim.adapter import AdapterConfig
    from turtlebot_sim.camera import CameraConfig
    from turtlebot_sim.world import DeployConfig

    _check_workers(args)
    return DeployConfig(
        perception=perception,
        **given(args, DeployConfig),
        adapter=AdapterConfig(**given(args, AdapterConfig)),
        detector=detector_config(args),
        laser=laser_config(args),
        camera=CameraConfig(name=camera, width=width, height=height),
        frames_per_step=frames_per_step,
        overlay=overlay,
        urdf_path=args.urdf,
    )


def _setup(args):
    """Validate everything common to both commands; returns (cfg, policy, extra config)."""
    from policy.util.io import check_output
    from turtlebot_sim.bodies import WAFFLE_URDF, check_urdf

    check_count("--episodes", args.episodes, 1, SEED_CAPACITY[args.phase])
    if args.json:
        check_output(args.json, (".json",))
    check_urdf(WAFFLE_URDF if args.urdf is None else args.urdf)
    cfg = scenario_config(args)
    return (cfg, *make_run_policy(args, cfg))


def _deploy_line(d: dict) -> str:
    rmse = (
        "-"
        if d["tracker_rmse_pos_m"] is None
        else f"{d['tracker_rmse_pos_m']:.3f} m / {d['tracker_rmse_vel_mps']:.3f} m/s"
    )
    split = ", ".join(f"{name} {frac:.0%}" for name, frac in d["time_split"].items() if (frac or 0) >= 0.005)
    return (
        f"pybullet+{d['perception']} ({d['speed_mode']}, k={d['k']:.4f}): path {d['path_length_all_m']:.2f} m, "
        f"tracker RMSE {rmse}, {d['real_time_factor']:.1f}x real time ({split})"
    )


def cmd_deploy(args):
    import_pybullet_quietly()
    from policy.runner.metrics import table_header, table_row
    from policy.util.io import replacing, write_json
    from policy.util.video import check_writable
    from turtlebot_sim.bag import BagPolicy, check_bag
    from turtlebot_sim.workers import deploy_cases

    if args.video:
        if args.backend != "local":
            raise UserError("--video: a video is recorded on this machine; drop --backend ray")
        check_writable(args.video)
    if args.bag:
        check_bag(args.bag)
    notes = (
        replacing(args.video),
        replacing(args.json),
        " (replaced the previous bag)" if args.bag and Path(args.bag).is_dir() else "",
    )
    if args.h264 and (args.width % 2 or args.height % 2):
        raise UserError(f"--h264 needs an even --width and --height, got {args.width}x{args.height}")
    deploy = _deploy_config(
        args,
        sensor_config(args).perception,
        args.camera,
        args.width,
        args.height,
        args.frames_per_step,
        not args.no_overlay,
    )
    cfg, policy, extra = _setup(args)
    if args.bag:
        policy = BagPolicy(policy)  # each case comes back with its record for the bag (DeployStats.bag)
    results, m = deploy_cases(  # the per-case results too: the bag is written from them
        policy,
        cfg,
        deploy,
        args.episodes,
        video=args.video,
        h264=args.h264,
        extra_config=extra,
        phase=args.phase,
        workers=args.workers,
        executor=executor(args),
    )
    print(table_header())
    print(table_row(m))
    print(_deploy_line(m["deploy"]))
    if args.video:
        v = m["deploy"]["video"]
        print(f"{v['frames']} frames of case 0 at {v['fps']:g} fps (model time) -> {args.video}{notes[0]}")
    if args.json:
        write_json(args.json, m)
        print(f"metrics -> {args.json}{notes[1]}")
    if args.bag:
        _write_bag(args.bag, m, results, deploy, args.phase, args.episodes, notes[2])


def _write_bag(path, m: dict, results: list, deploy, phase: str, episodes: int, note: str = "") -> None:
    """One PyBullet run's bag (its policy ran wrapped in `BagPolicy`), from its per-case results."""
    from turtlebot_sim.bag import write_bag
    from turtlebot_sim.bodies import WAFFLE_URDF

    d = m["deploy"]
    run = {"policy": m["policy"], "scenario": m["scenario"], "phase": phase, "episodes": episodes}
    run |= {"k": d["k"], "control_period_s": d["control_period_s"]}  # what `st2orl replay` needs
    urdf = deploy.urdf_path or WAFFLE_URDF
    counts = write_bag(path, [r[1].bag for r in results], {**run, "config": m["config"]}, m["cases"], urdf)
    print(
        f"bag: {sum(counts.values())} messages on {len(counts)} topics, cases 0..{episodes - 1} one after "
        f"another -> {path}{note}"
    )


def row_bag(prefix: str, label: str) -> str:
    """`sim2sim --bag PREFIX`: the bag of one PyBullet row, PREFIX_<its label>."""
    return f"{prefix}_" + re.sub(r"[^a-z0-9]+", "_", label.lower()).strip("_")


def sim2sim_rows(perception: str) -> tuple:
    """(label, PyBullet perception or None for the 2D world) of `sim2sim` without --ladder."""
    return ("2D", None), ("PyBullet + truth", "truth"), (f"PyBullet + {perception}", perception)


def sim2sim_table(results: dict, first: str = "world") -> str:
    """Markdown table, one row per world (see `turtlebot_sim.ladder.rows_table`)."""
    from turtlebot_sim.ladder import rows_table

    return rows_table(results, first)


def _check_ladder_args(args) -> None:
    if not args.ladder:
        return
    if given := detector_flags(args):
        raise UserError(
            f"{given[0]}: --ladder fixes its sensor rungs (5: no misses, unlimited range; 6: 10% "
            f"missed, 3.5 m; 7: the LDS-01 laser); drop {given[0]} or drop --ladder"
        )
    if args.perception != "tracker":
        raise UserError(f"--perception {args.perception}: --ladder has a rung for each perception; drop one")


def cmd_sim2sim(args):
    import_pybullet_quietly()
    from policy.util.io import replacing, write_json
    from turtlebot_sim.bag import BagPolicy, check_bag
    from turtlebot_sim.ladder import LADDER, Rung, flip_lines, flips, run_rows

    _check_ladder_args(args)
    if not args.ladder:
        sensor_config(args)  # its flags' checks: the perceived row's sensor
    base = _deploy_config(args, "truth")
    rows = (
        LADDER
        if args.ladder
        else [
            Rung(label, "2d") if perception is None else Rung(label, "pybullet", perception)
            for label, perception in sim2sim_rows(args.perception)
        ]
    )
    bags = {r.label: row_bag(args.bag, r.label) for r in rows if r.world == "pybullet"} if args.bag else {}
    for path in bags.values():
        check_bag(path)
    cfg, policy, extra = _setup(args)
    if bags:
        policy = BagPolicy(policy)  # each PyBullet case comes back with its record for the bag
    note = replacing(args.json)
    t0 = time.perf_counter()
    cases = {} if bags else None
    results = run_rows(
        rows, policy, cfg, base, args.episodes, args.phase, args.workers, extra, executor=executor(args), cases=cases
    )
    elapsed = time.perf_counter() - t0
    table = sim2sim_table(results, "rung" if args.ladder else "world")
    print(
        f"{policy.name}, {cfg.scenario}, {args.phase} cases 0..{args.episodes - 1}, speed mode {base.speed_mode}, "
        f"{args.workers} worker(s), {elapsed / 60:.1f} min"
    )
    print(table)
    for label, m in results.items():
        if "perception" in m.get("deploy", {}):
            print(f"{label}: {_deploy_line(m['deploy'])}")
    changed = flip_lines(results)
    if args.ladder:
        print("\n".join(changed))
    for r in rows:
        if r.label in bags:
            _write_bag(bags[r.label], results[r.label], cases[r.label], r.deploy(base), args.phase, args.episodes)
    if args.json:
        write_json(
            args.json,
            {
                "policy": policy.name,
                "scenario": cfg.scenario,
                "phase": args.phase,
                "episodes": args.episodes,
                "speed_mode": base.speed_mode,
                "workers": args.workers,
                "elapsed_s": elapsed,
                "deploy": base.to_dict(),
                "table": table,
                "rows": [{"label": r.label, "world": r.world, "perception": r.perception} for r in rows],
                "results": results,
                "flips": flips(results),
            },
        )
        print(f"metrics -> {args.json}{note}")


def cmd_export(args):
    from policy.agents.checkpoint import read_checkpoint
    from policy.agents.make import checkpoint_path
    from policy.util.io import check_output, replacing

    if args.policy == "orca" or args.policy.endswith(".onnx"):
        raise UserError(
            f"--policy {args.policy}: not a learned policy's checkpoint; give a shipped learned policy or a .pt file"
        )
    check_output(args.out, (".onnx",))
    if (args.speed_scale is not None or args.offset != DEFAULT_OFFSET) and not args.unicycle:
        raise UserError("--speed-scale, --offset: shape the unicycle output; add --unicycle")
    from turtlebot_sim.export import export_onnx  # torch: only this command pays for it

    path = checkpoint_path(args.policy, args.scenario or "simple")
    note = replacing(args.out)
    speed = (1.0 if args.speed_scale is None else args.speed_scale) if args.unicycle else None
    info = export_onnx(read_checkpoint(path), args.out, speed, args.offset)
    shapes = ", ".join(f"{name} {tuple(info['shapes'][name])}" for name in info["inputs"])
    print(
        f"{info['algo']} ({info['env_config']['scenario']}, {path}) -> {args.out}{note}: inputs {shapes}; "
        f"outputs {', '.join(info['outputs'])} (docs/robot_interface.md)"
    )


HARNESS = {
    "deploy": "run a policy on the PyBullet TurtleBot3 Waffle (headless)",
    "sim2sim": "the same test cases in 2D, PyBullet + truth and PyBullet + tracker (or laser) "
    "(--ladder: seven rungs that each add one thing)",
}


def add_commands(sub):
    """Register the harness's subcommands on the `st2orl` subparsers. deploy's and sim2sim's flags come
    from DeployConfig, whose module loads PyBullet (a second): their parsers are built when they run."""
    for name, help in HARNESS.items():
        sub.add_parser(name, help=help, add_help=False).delegate = functools.partial(_parse_harness, name)

    p = sub.add_parser(
        "export",
        help="a learned policy as one ONNX graph for a robot: world-frame states in, "
        "velocity out (docs/robot_interface.md; needs pip install 'st2orl[onnx]')",
    )
    p.add_argument("--policy", required=True, help="a shipped learned policy or a checkpoint path (.pt)")
    p.add_argument(
        "--scenario",
        choices=sorted(SCENARIOS),
        default=None,
        help="the shipped policy's scenario (default simple; a path carries its own)",
    )
    p.add_argument("--format", choices=("onnx",), default="onnx")
    p.add_argument("--out", required=True, help="FILE.onnx")
    p.add_argument(
        "--unicycle",
        action="store_true",
        help="also output the differential-drive (v, omega) through the harness's adapter law and the Waffle's limits",
    )
    p.add_argument(
        "--speed-scale",
        type=float,
        default=None,
        help="with --unicycle: real m/s per model m/s (default 1; the harness's dynamic similarity is k = 0.1948)",
    )
    p.add_argument("--offset", type=float, default=DEFAULT_OFFSET, help="with --unicycle: the adapter's offset (m)")
    p.set_defaults(func=cmd_export)


def _parse_harness(name: str, args: list[str], namespace=None):
    return harness_parser(name).parse_known_args(args, namespace)


@functools.cache
def harness_parser(name: str) -> Parser:
    """The parser of `st2orl deploy` or `st2orl sim2sim`."""
    if name == "deploy":
        p = Parser(prog="st2orl deploy", description=HARNESS["deploy"])
        _add_deploy_args(p)
        add_perception_arg(p)
        p.add_argument("--video", help="MP4 of the first episode (test case 0)")
        p.add_argument("--camera", choices=CAMERA_NAMES, default="topdown", help="video viewpoint")
        p.add_argument("--width", type=int, default=640, help="video width, pixels")
        p.add_argument("--height", type=int, default=480, help="video height, pixels")
        p.add_argument(
            "--frames-per-step",
            type=int,
            default=3,
            help="video frames per model step (the video plays in model time: fps = this / dt)",
        )
        p.add_argument("--no-overlay", action="store_true", help="no time/event/distance text on the video")
        p.add_argument("--h264", action="store_true", help="browser-playable H.264 instead of mp4v")
        p.add_argument(
            "--bag",
            metavar="OUT",
            help="also a ROS 2 bag of the run (rosbag2 folder, MCAP storage; every case in its own time range): "
            "/tf, /odom, /cmd_vel, /goal_pose, the humans as markers, /scan with the laser, the camera with "
            "--video (needs pip install 'st2orl[ros]')",
        )
        p.set_defaults(func=cmd_deploy)
        return p
    p = Parser(prog="st2orl sim2sim", description=HARNESS["sim2sim"])
    _add_deploy_args(p)
    p.add_argument(
        "--ladder",
        action="store_true",
        help="seven rungs: 2D holonomic, 2D unicycle, + wheels and control period, PyBullet + truth, "
        "+ tracker, + 3.5 m range and 10%% missed detections, the LDS-01 laser; lists the cases that flip",
    )
    p.add_argument(
        "--bag",
        metavar="PREFIX",
        help="also a ROS 2 bag of each PyBullet row, PREFIX_<row> (as deploy --bag; pip install 'st2orl[ros]')",
    )
    p.add_argument(
        "--perception",
        choices=("tracker", "laser"),
        default="tracker",
        help="the third row's perception (without --ladder): the tracker's centre sensor or the laser",
    )
    p.set_defaults(func=cmd_sim2sim)
    return p
