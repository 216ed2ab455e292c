"""A policy run open-loop on a ROS 2 bag: what it would have commanded on a recorded run (`st2orl replay`).

The bag is read as a world (`BagWorld`): its states come from the bag, step after step, whatever the
policy does, and the common runner (`policy.runner.rollout.run_episodes`) drives the policy through
them exactly as a deploy does (frame stack, per-row state, `reset` per case). Each step's state is
the robot's pose from /odom (from /st2orl/robot where the bag has it: the same x, y, and the heading
not rounded through a quaternion), its goal from /goal_pose, its velocity as the deploy's state held
it (the previous command, clipped, or the mean over the step) and the humans the policy was shown
(/st2orl/humans, `turtlebot_sim.bag`). Each action becomes the adapter's (v, omega) at that step's
heading, and is compared with the bag's /cmd_vel at the same stamp.

A bag that `st2orl deploy --bag` wrote replays to its own commands bit for bit: the same holonomic
actions (its /st2orl/action) and the same (v, omega). A bag from elsewhere names its topics by flags;
its steps are the people topic's messages, the pose at each the latest /odom at or before it.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from policy.crowd.config import CrowdConfig
from policy.crowd.reward import RUNNING, TIMEOUT
from policy.crowd.state import CrowdState
from policy.crowd.world import StepResult, clip_action
from policy.runner.rollout import run_episodes
from policy.util.errors import UserError
from turtlebot_sim.adapter import AdapterConfig
from turtlebot_sim.bag import HUMAN_FIELDS, ROBOT_FIELDS, Messages, Topic, adapter_twist, topic_of, write_raw
from turtlebot_sim.options import ROBOT_VELOCITIES


@dataclass(frozen=True)
class ReplayTopics:
    """Where the replay reads (and what it writes); a bag from elsewhere names its own."""

    odom: str = "/odom"
    goal: str = "/goal_pose"
    people: str = "/st2orl/humans"
    cmd_vel: str = "/cmd_vel"
    out: str = "/cmd_vel_replay"  # the policy's (v, omega), written into OUT
    robot: str = "/st2orl/robot"  # where present, the pose exactly (the heading unrounded by /odom's quaternion)

    def __post_init__(self):
        for name in ("odom", "goal", "people", "cmd_vel", "out", "robot"):
            value = getattr(self, name)
            if not (isinstance(value, str) and value.startswith("/") and len(value) > 1 and " " not in value):
                flag = "--topic" if name == "out" else "--" + name.replace("_", "-")
                raise UserError(f"{flag}: a ROS topic name starting with /, got {value!r}")


@dataclass
class BagCase:
    """One recorded case: its steps' stamps, the robot's poses, its goal, the humans shown, the
    commands (and actions) recorded at each step."""

    case: int | None
    seed: int | None
    event: str | None
    stamps: list = field(default_factory=list)  # ns, one per step (the people topic's)
    poses: list = field(default_factory=list)  # (x, y, yaw)
    goals: list = field(default_factory=list)  # (gx, gy)
    humans: list = field(default_factory=list)  # (H, 5)
    seen: list = field(default_factory=list)  # (H,) bool
    cmd: list = field(default_factory=list)  # recorded (v, omega) per step, None where there is none
    action: list = field(default_factory=list)  # recorded holonomic action per step, or None


@dataclass
class Bag:
    """What the replay reads of a bag: its config (None: not a deploy's), cases, and every message raw."""

    path: Path
    config: dict | None
    cases: list[BagCase]
    connections: list  # rosbags Connections, in the bag's order
    messages: list  # (connection, stamp ns, raw bytes)


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _latest(stamps: list[int], t: int) -> int | None:
    """Index of the last stamp <= t (stamps sorted), or None."""
    i = int(np.searchsorted(stamps, t, side="right")) - 1
    return i if i >= 0 else None


def read_bag(path, topics: ReplayTopics = ReplayTopics()) -> Bag:
    """The cases of a rosbag2 folder, refused in one line when it is not one or lacks a topic it needs."""
    from rosbags.highlevel import AnyReader  # optional: pip install 'st2orl[ros]'

    path = Path(path)
    if not (path / "metadata.yaml").is_file():
        what = "no such folder" if not path.exists() else "not a rosbag2 bag (no metadata.yaml)"
        raise UserError(f"{path}: {what}; give the bag's folder (OUT of deploy --bag, or ros2 bag record -o OUT)")
    try:
        with AnyReader([path]) as reader:
            connections = list(reader.connections)
            names = {c.topic for c in connections}
            need = {"--odom": topics.odom, "--goal": topics.goal, "--people": topics.people}
            missing = [f"{t} ({flag})" for flag, t in need.items() if t not in names]
            if missing:
                raise UserError(
                    f"{path}: no {', '.join(missing)} in the bag (it has {', '.join(sorted(names))}); "
                    "name them with the flags"
                )
            types = {c.topic: c.msgtype for c in connections}
            kinds = {
                "--odom": (topics.odom, "nav_msgs/msg/Odometry"),
                "--goal": (topics.goal, "geometry_msgs/msg/PoseStamped"),
                "--people": (topics.people, "std_msgs/msg/Float64MultiArray"),
                "--cmd-vel": (topics.cmd_vel, "geometry_msgs/msg/Twist"),
                "--robot": (topics.robot, "std_msgs/msg/Float64MultiArray"),
            }
            for flag, (topic, kind) in kinds.items():
                if topic in types and types[topic] != kind:
                    raise UserError(f"{flag} {topic}: is {types[topic]} in {path}, the replay reads a {kind}")
            if topics.out in names:
                raise UserError(f"--topic {topics.out}: the bag has that topic already; name another")
            messages = list(reader.messages())
            wanted = {topics.odom, topics.goal, topics.people, topics.cmd_vel, topics.robot}
            wanted |= {"/st2orl/action", "/st2orl/config", "/st2orl/case"}  # a deploy's, where present
            decoded = {}
            for conn, t, raw in messages:
                if conn.topic in wanted:
                    decoded.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    except UserError:
        raise
    except Exception as e:  # rosbags' own errors: a damaged or foreign file
        raise UserError(f"{path}: cannot be read as a rosbag2 bag ({type(e).__name__}: {e})") from None
    config = json.loads(decoded["/st2orl/config"][0][1].data) if "/st2orl/config" in decoded else None
    cases = _cases(decoded, topics)
    if not cases:
        raise UserError(f"{path}: no step on {topics.people} with an /odom and a goal before it")
    return Bag(path, config, cases, connections, messages)


def _cases(decoded: dict, topics: ReplayTopics) -> list[BagCase]:
    odom = decoded.get(topics.odom, [])
    odom_t = [t for t, _ in odom]
    goal = decoded.get(topics.goal, [])
    goal_t = [t for t, _ in goal]
    cmd = decoded.get(topics.cmd_vel, [])
    cmd_t = [t for t, _ in cmd]
    action = dict(decoded.get("/st2orl/action", []))
    robot = {t: np.asarray(m.data, float) for t, m in decoded.get(topics.robot, [])}
    starts = [(t, json.loads(m.data)) for t, m in decoded.get("/st2orl/case", [])] or [(-1, {})]
    cases = []
    for i, (start, row) in enumerate(starts):
        end = starts[i + 1][0] if i + 1 < len(starts) else math.inf
        case = BagCase(row.get("case"), row.get("seed"), row.get("event"))
        for t, msg in decoded.get(topics.people, []):
            o, g = _latest(odom_t, t), _latest(goal_t, t)
            if not start <= t < end or o is None or g is None:
                continue
            pose = odom[o][1].pose.pose
            case.stamps.append(t)
            if t in robot:  # the policy's own row: x, y as /odom's, the heading exact
                case.poses.append((robot[t][0], robot[t][1], robot[t][ROBOT_FIELDS.index("yaw")]))
            else:
                case.poses.append((pose.position.x, pose.position.y, _yaw(pose.orientation)))
            case.goals.append((goal[g][1].pose.position.x, goal[g][1].pose.position.y))
            rows = np.asarray(msg.data, float)
            if rows.size % len(HUMAN_FIELDS):
                raise UserError(f"--people {topics.people}: {rows.size} numbers, not rows of {', '.join(HUMAN_FIELDS)}")
            rows = rows.reshape(-1, len(HUMAN_FIELDS))
            case.humans.append(rows[:, :5].copy())
            case.seen.append(rows[:, 5] > 0.5)
            case.action.append(action.get(t))
        for n, t in enumerate(case.stamps):  # the first command at or after the step, before the next one
            nxt = case.stamps[n + 1] if n + 1 < len(case.stamps) else end
            j = int(np.searchsorted(cmd_t, t, side="left"))
            case.cmd.append((cmd[j][1].linear.x, cmd[j][1].angular.z) if j < len(cmd_t) and cmd_t[j] < nxt else None)
        if len(case.stamps) > 1:
            cases.append(case)
    return cases


class BagWorld:
    """A recorded case as a `policy.runner.rollout.World`: `step` moves to the next recorded state
    whatever the action (open loop), noting the action; the robot's velocity in the state is the
    deploy's (`robot_velocity`: the clipped command, or the mean over the step)."""

    peek_humans = None  # no crowd to ask for its next step (--lookahead cv only)

    def __init__(self, cfg: CrowdConfig, case: BagCase, robot_velocity: str = "commanded", truth: bool = False):
        if robot_velocity not in ROBOT_VELOCITIES:
            raise UserError(
                f"--robot-velocity: unknown {robot_velocity!r}; choose one of {', '.join(ROBOT_VELOCITIES)}"
            )
        self.cfg, self.case, self.robot_velocity, self.truth = cfg, case, robot_velocity, truth

    def reset(self, seed: int, stop=None) -> CrowdState:  # a recorded crowd: no spawn to stop
        self.n, self.vel, self.actions = 0, (0.0, 0.0), []
        return self.state()

    def step(self, action) -> StepResult:
        ax, ay = clip_action(action, self.cfg.v_pref)
        self.actions.append(tuple(float(a) for a in action))
        (x0, y0, _), self.n = self.case.poses[self.n], self.n + 1
        x, y, _ = self.case.poses[self.n]
        dt = self.cfg.dt
        self.vel = (ax, ay) if self.robot_velocity == "commanded" else ((x - x0) / dt, (y - y0) / dt)
        done = self.n == len(self.case.stamps) - 1
        return StepResult(0.0, (self.case.event or TIMEOUT) if done else RUNNING, math.inf, 0.0)

    def state(self) -> CrowdState:
        c, cfg = self.case, self.cfg
        x, y, yaw = c.poses[self.n]
        gx, gy = c.goals[self.n]
        robot = np.array([x, y, *self.vel, cfg.radius, gx, gy, cfg.v_pref, yaw])
        seen = c.seen[self.n]
        return CrowdState(robot, c.humans[self.n].copy(), None if self.truth or seen.all() else seen.copy())


@dataclass
class Replayed:
    """One case replayed: the policy's actions and (v, omega) per step, and their distance to the bag's."""

    case: BagCase
    actions: list
    twists: list

    def summary(self) -> dict:
        rec = [(i, c) for i, c in enumerate(self.case.cmd) if c is not None]
        dv = np.array([self.twists[i][0] - c[0] for i, c in rec])
        dw = np.array([self.twists[i][1] - c[1] for i, c in rec])
        acts = [(i, a) for i, a in enumerate(self.case.action[: len(self.actions)]) if a is not None]
        same = sum(1 for i, a in acts if (a.vector.x, a.vector.y) == self.actions[i][:2])
        return {
            "case": self.case.case,
            "seed": self.case.seed,
            "steps": len(self.actions),
            "compared": len(rec),
            "max_abs_dv_mps": float(np.abs(dv).max()) if len(rec) else None,
            "max_abs_domega_radps": float(np.abs(dw).max()) if len(rec) else None,
            "rms_dv_mps": float(np.sqrt(np.mean(dv**2))) if len(rec) else None,
            "rms_domega_radps": float(np.sqrt(np.mean(dw**2))) if len(rec) else None,
            "actions_compared": len(acts),
            "actions_identical": same,
        }


def replay(bag: Bag, policy, cfg: CrowdConfig, k: float, adapter: AdapterConfig, robot_velocity: str, truth: bool):
    """Every case of `bag` through `policy`, open loop; one `Replayed` per case."""
    out = []
    for case in bag.cases:
        world = BagWorld(cfg, case, robot_velocity, truth)
        run_episodes([world], policy, [case.seed or 0], [case.case or 0])
        twists = []
        for action, (_, _, yaw) in zip(world.actions, case.poses):
            ax, ay = clip_action(action, cfg.v_pref)
            twists.append(adapter_twist(adapter, ax * k, ay * k, yaw))
        out.append(Replayed(case, world.actions, twists))
    return out


def write_replay(path, bag: Bag, replayed: list[Replayed], topics: ReplayTopics, summary: dict) -> dict:
    """OUT: every message of the bag, the policy's (v, omega) on `topics.out` at each step's stamp and the
    summary on /st2orl/replay (latched), atomically (`turtlebot_sim.bag.write_raw`)."""
    msgs = Messages()
    copied = [  # as recorded: their definitions, type hashes and QoS
        Topic(c.topic, c.msgtype, c.msgdef.data, c.digest, qos=tuple(c.ext.offered_qos_profiles))
        for c in bag.connections
    ]
    out = topic_of(msgs, topics.out, "geometry_msgs/msg/Twist")
    note = dataclasses.replace(topic_of(msgs, "/st2orl/replay", "std_msgs/msg/String"), latched=True)
    messages = [(c.topic, t, bytes(raw)) for c, t, raw in bag.messages]
    first = min([t for _, t, _ in messages], default=0)
    messages.append(("/st2orl/replay", first, msgs.store.serialize_cdr(msgs.string(json.dumps(summary)), note.msgtype)))
    for r in replayed:
        for t, (v, omega) in zip(r.case.stamps, r.twists):
            messages.append((topics.out, t, msgs.store.serialize_cdr(msgs.twist(v, omega), out.msgtype)))
    messages.sort(key=lambda m: m[1])  # stable: at one stamp, the bag's messages first
    return write_raw(path, [*copied, out, note], messages, {"st2orl.replay": json.dumps(summary)})
