"""`st2orl replay`: a policy run open-loop on a ROS 2 bag, its commands beside the bag's (`turtlebot_sim.replay`).

Its imports are lazy, as every command's (`policy.cli`): rosbags and torch only when it runs."""

from __future__ import annotations

import math
from pathlib import Path

from policy.cli.flags import count, metres
from policy.crowd.config import SCENARIOS
from policy.util.errors import UserError
from turtlebot_sim.options import ROBOT_VELOCITIES


def _world(args, bag):
    """The CrowdConfig, speed scale k, adapter, robot velocity and perception the bag was run with (its
    /st2orl/config), or the flags' for a bag from elsewhere."""
    import dataclasses

    from policy.crowd.config import CrowdConfig
    from turtlebot_sim.adapter import AdapterConfig

    config = bag.config or {}
    run = config.get("config", {})
    humans = len(bag.cases[0].humans[0])
    if run:
        fields = {f.name for f in dataclasses.fields(CrowdConfig)}
        cfg = CrowdConfig.from_dict({k: v for k, v in run.items() if k in fields})
        if args.scenario and args.scenario != cfg.scenario:
            raise UserError(f"--scenario {args.scenario}: the bag was recorded in {cfg.scenario}; drop --scenario")
    else:
        cfg = CrowdConfig(scenario=args.scenario or "simple", human_num=humans)
    if humans != cfg.human_num:
        raise UserError(f"{bag.path}: {humans} humans per step on the people topic, its config says {cfg.human_num}")
    deploy = run.get("deploy", {})
    k = args.speed_scale if args.speed_scale is not None else config.get("k", 1.0)
    adapter = AdapterConfig(**deploy["adapter"]) if "adapter" in deploy else AdapterConfig()
    velocity = args.robot_velocity or deploy.get("robot_velocity", "commanded")
    return cfg, k, adapter, velocity, deploy.get("perception") == "truth", run


def cmd_replay(args):
    from policy.agents.make import make_policy
    from policy.util.io import check_output, replacing, write_json
    from turtlebot_sim.bag import check_bag
    from turtlebot_sim.replay import ReplayTopics, read_bag, replay, write_replay

    topics = ReplayTopics(args.odom, args.goal, args.people, args.cmd_vel, args.topic, args.robot)
    if args.out:
        check_bag(args.out, "--out")
        if Path(args.out).resolve() == Path(args.file).resolve():
            raise UserError(f"--out {args.out}: is the bag being replayed; give another folder")
    if args.json:
        check_output(args.json, (".json",))
    if args.speed_scale is not None and not (math.isfinite(args.speed_scale) and args.speed_scale > 0):
        raise UserError(f"--speed-scale: must be a finite number > 0, got {args.speed_scale}")
    notes = " (replaced the previous bag)" if args.out and Path(args.out).is_dir() else "", replacing(args.json)
    bag = read_bag(args.file, topics)
    cfg, k, adapter, velocity, truth, run = _world(args, bag)
    safety = args.safety_space if args.safety_space is not None else run.get("safety_space", 0.2)
    nearest = args.nearest if args.nearest is not None else run.get("nearest")
    policy = make_policy(args.policy, cfg, safety, lookahead="cv", nearest=nearest)
    replayed = replay(bag, policy, cfg, k, adapter, velocity, truth)
    cases = [r.summary() for r in replayed]
    worst = {
        key: max((c[key] for c in cases if c[key] is not None), default=None)
        for key in ("max_abs_dv_mps", "max_abs_domega_radps")
    }
    summary = {
        "bag": str(args.file),
        "policy": policy.name,
        "k": k,
        "robot_velocity": velocity,
        **worst,
        "cases": cases,
    }
    for c in cases:
        d = (
            "no /cmd_vel to compare"
            if c["compared"] == 0
            else (f"max |dv| {c['max_abs_dv_mps']:.3g} m/s, max |domega| {c['max_abs_domega_radps']:.3g} rad/s")
        )
        same = f"; actions identical {c['actions_identical']}/{c['actions_compared']}" if c["actions_compared"] else ""
        print(f"case {c['case']} (seed {c['seed']}): {c['steps']} steps, {d}{same}")
    print(
        f"{policy.name} on {args.file}: {len(cases)} case(s), max |dv| {worst['max_abs_dv_mps']} m/s, "
        f"max |domega| {worst['max_abs_domega_radps']} rad/s against {topics.cmd_vel}"
    )
    if args.out:
        n = write_replay(args.out, bag, replayed, topics, summary)
        print(f"bag: {sum(n.values())} messages, the policy's commands on {topics.out} -> {args.out}{notes[0]}")
    if args.json:
        write_json(args.json, summary)
        print(f"summary -> {args.json}{notes[1]}")


def add_commands(sub) -> None:
    p = sub.add_parser(
        "replay",
        help="a policy open-loop on a ROS 2 bag (deploy --bag's, or named topics): its commands beside the "
        "bag's /cmd_vel (needs pip install 'st2orl[ros]')",
    )
    p.add_argument("file", metavar="BAG", help="a rosbag2 folder (deploy --bag OUT, or ros2 bag record -o OUT)")
    p.add_argument("--policy", required=True, help="orca, a shipped learned policy, a checkpoint (.pt) or .onnx")
    p.add_argument("--out", default=None, help="a new bag: the input's messages and the policy's commands (--topic)")
    p.add_argument("--json", default=None, help="the summary (per case: distance to the bag's commands)")
    p.add_argument(
        "--scenario",
        choices=sorted(SCENARIOS),
        default=None,
        help="a bag without /st2orl/config (from elsewhere): its world (default simple)",
    )
    p.add_argument(
        "--speed-scale",
        type=float,
        default=None,
        help="real m/s per model m/s (default: the bag's k, else 1)",
    )
    p.add_argument(
        "--robot-velocity",
        choices=ROBOT_VELOCITIES,
        default=None,
        help="the robot's velocity in the policy's state (default: the bag's, else commanded)",
    )
    p.add_argument("--safety-space", type=metres, default=None, help="orca: its safety space (default: the bag's)")
    p.add_argument("--nearest", type=count, default=None, metavar="K", help="the K nearest humans (default: the bag's)")
    g = p.add_argument_group("topics (a bag from elsewhere)")
    g.add_argument("--odom", default="/odom", help="nav_msgs/Odometry: the robot's pose")
    g.add_argument("--goal", default="/goal_pose", help="geometry_msgs/PoseStamped: its goal")
    g.add_argument(
        "--people",
        default="/st2orl/humans",
        help="std_msgs/Float64MultiArray (H, 6) [px, py, vx, vy, radius, seen] per step, model units",
    )
    g.add_argument("--cmd-vel", default="/cmd_vel", help="geometry_msgs/Twist: the commands to compare with")
    g.add_argument("--topic", default="/cmd_vel_replay", help="where OUT gets the policy's (v, omega)")
    g.add_argument(
        "--robot",
        default="/st2orl/robot",
        help="std_msgs/Float64MultiArray, the policy's robot row: where present, the pose (its heading exact)",
    )
    p.set_defaults(func=cmd_replay)
