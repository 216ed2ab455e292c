"""Arguments that several `st2orl` commands share, and their checks (the 2D and PyBullet commands)."""

from __future__ import annotations

import argparse
import sys

from policy.agents.methods import SHIPPED
from policy.crowd.config import HUMAN_MODELS, MAX_HUMANS, PERCEPTIONS, SCENARIOS, CrowdConfig
from policy.util.errors import UserError
from policy.util.executor import BACKENDS, Executor


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows a flag's default unless it has none (None, False) or its help already says it."""

    def _get_help_string(self, action):
        if action.default in (None, False) or "default" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """Every `st2orl` parser: defaults in --help, and a mistake in one line."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)  # --help shows defaults
        super().__init__(*args, **kwargs)

    def error(self, message):  # one line instead of argparse's usage block
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def count(text: str) -> int:
    """argparse type of an integer flag that also takes 5e5 or 500_000."""
    try:
        value = float(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not value.is_integer():
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    return int(value)


def add_world_args(p, several: bool = False, query_env: bool = True) -> None:
    """`query_env`: the world can answer a value lookahead's query for the crowd's next step (2D only)."""
    p.add_argument(
        "--policy",
        default=["orca"] if several else "orca",
        nargs="+" if several else None,
        help=f"orca, a shipped learned policy ({', '.join(SHIPPED)}), a checkpoint path (.pt) or an "
        "exported policy (.onnx, from `st2orl export`)" + ("; several give one panel each" if several else ""),
    )
    lookaheads = ("query_env", "cv") if query_env else ("cv",)
    p.set_defaults(default_lookahead=lookaheads[0])
    p.add_argument(
        "--lookahead",
        choices=lookaheads,
        default=None,
        help="cadrl, lstm_rl, sarl: the humans' next step from the world (query_env, CrowdNav's "
        "privileged default) or at constant velocity (cv, deployable)"
        if query_env
        else "cadrl, lstm_rl, sarl: humans at constant velocity (the only mode outside the 2D world)",
    )
    p.add_argument(
        "--scenario",
        choices=sorted(SCENARIOS),
        default=None,
        help="default: the checkpoint's own scenario, else simple",
    )
    add_humans_arg(p)
    p.add_argument(
        "--nearest",
        type=count,
        default=None,
        metavar="K",
        help="the policy perceives only the K humans nearest the robot (default: all); among more humans "
        "than it was trained with, K = that count shows it a crowd of the size it knows",
    )
    p.add_argument("--time-limit", type=float, default=CrowdConfig.time_limit, help="seconds")
    p.add_argument(
        "--robot-visible", action="store_true", help="humans react to the robot (ORCA: an agent; sfm: a repulsion)"
    )
    p.add_argument(
        "--human-model",
        choices=HUMAN_MODELS,
        default="orca",
        help="what moves the humans: orca (the training crowd) or sfm (social force, PySocialForce's model "
        "and defaults); the same spawns and goals either way",
    )
    p.add_argument("--safety-space", type=float, default=0.2, help="ORCA robot's safety space (m)")


def add_humans_arg(p) -> None:
    p.add_argument(
        "--humans",
        type=count,
        default=None,
        help=f"humans in the crowd (default: the scenario's, {SCENARIOS['simple']} simple and "
        f"{SCENARIOS['complex']} complex; at most {MAX_HUMANS}); a set-based policy reads any number, an MLP "
        "(iql) only its own",
    )


def scenario_config(args) -> CrowdConfig:
    """The world of this run; `--scenario` defaults to the one the checkpoint was trained on."""
    from policy.agents.make import policy_scenario  # lazy: it brings torch, which parsing does not need

    specs = args.policy if isinstance(args.policy, list) else [args.policy]
    scenario = args.scenario or next((s for s in map(policy_scenario, specs) if s), "simple")
    return CrowdConfig(
        scenario=scenario,
        human_num=args.humans,
        time_limit=args.time_limit,
        robot_visible=args.robot_visible,
        human_model=args.human_model,
    )


def make_run_policy(args, cfg: CrowdConfig, spec: str | None = None):
    """The policy of `--policy` (or `spec`), and the extra config its metrics JSON records."""
    from policy.agents.make import make_policy  # lazy: torch

    spec = args.policy if spec is None else spec
    lookahead = args.lookahead or args.default_lookahead
    policy = make_policy(spec, cfg, args.safety_space, lookahead=lookahead, nearest=args.nearest)
    if args.lookahead and not hasattr(policy, "mode") and not isinstance(args.policy, list):  # render: its own check
        raise UserError(
            f"--lookahead: only the value methods (cadrl, lstm_rl, sarl) look ahead; --policy {spec} does not"
        )
    extra = {"safety_space": args.safety_space} if spec == "orca" else {"checkpoint": spec}
    if args.nearest is not None:
        extra["nearest"] = args.nearest
    if policy.trained_humans not in (None, cfg.human_num):
        extra["trained_humans"] = n = policy.trained_humans
        takes_it = cfg.human_num > n and not args.nearest and not policy.remembers_rows
        hint = f" (--nearest {n} shows it the {n} nearest)" if takes_it else ""
        note = f"note: --policy {spec} was trained among {n} humans; this run has {cfg.human_num}{hint}"
        print(note, file=sys.stderr)
    trained = policy.trained_sensor
    if trained is not None:
        from policy.perception.sensor import SensorConfig  # lazy: as detector_config

        if not hasattr(args, "perception") or sensor_config(args) != SensorConfig.from_dict(trained):
            extra["trained_sensor"] = trained
            print(
                f"note: --policy {spec} was trained on what a sensor showed; this run's perception differs "
                f"(trained for {' '.join(sensor_flags(trained))})",
                file=sys.stderr,
            )
    if hasattr(policy, "mode"):  # a value lookahead
        extra["lookahead"] = policy.mode
    return policy, extra


def add_case_args(p, validation_for: str) -> None:
    """--episodes, --phase and --json of the commands that run numbered cases."""
    p.add_argument(
        "--episodes",
        type=count,
        default=500,
        help="cases 0..N-1: test up to 1000 (seeds 1000..1999), val up to 1000 (seeds 0..999)",
    )
    p.add_argument(
        "--phase",
        choices=("test", "val"),
        default="test",
        help=f"test cases (seeds 1000+) or validation cases (seeds 0-999, for {validation_for})",
    )
    p.add_argument("--json", help="write the metrics here")


def add_threads_arg(p) -> None:
    """Every command that runs torch takes --threads, under the rule of policy.util.threads."""
    p.add_argument(
        "--threads",
        type=count,
        default=None,
        help="torch threads for this process (default 1: never oversubscribes a shared machine; "
        "at most the usable cores)",
    )


def add_perception_arg(p, what: str = "") -> None:
    p.add_argument(
        "--perception",
        choices=PERCEPTIONS,
        default="truth",
        help="truth: true pedestrian states; tracker: a range sensor's noisy detections of each centre through the "
        "Kalman tracker; laser: the LDS-01's scan of the legs (occlusion, its range and noise) through a scan "
        "detector and the same tracker (policy.perception.sensor)" + (f"; {what}" if what else ""),
    )


def range_arg(text: str) -> float | None:
    """argparse type of --laser-range: metres, or none for an unlimited (ideal) laser."""
    if text.lower() == "none":
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected metres or none, got {text!r}") from None


def add_detector_args(p) -> None:
    """The sensor of tracker perception (`policy.perception.tracker.DetectorConfig`) and the laser's
    (`policy.perception.laser.LaserConfig`)."""
    p.add_argument("--miss-prob", type=float, default=0.0, help="tracker perception: detection miss probability")
    p.add_argument(
        "--max-range", type=float, default=None, help="tracker perception: detection range, m (the LDS reaches 3.5)"
    )
    g = p.add_argument_group("laser perception (the LDS-01: 360 beams, 0.12-3.5 m, 10 mm / 3.5 % noise)")
    g.add_argument(
        "--laser-range", type=range_arg, default=LASER_DEFAULTS["range_max"], metavar="M", help="m, or none: unlimited"
    )
    g.add_argument(
        "--laser-body",
        choices=("legs", "disc"),
        default=LASER_DEFAULTS["body"],
        help="what of a person the scan cuts: two shins at 0.132 m, or the 0.3 m body disc",
    )
    g.add_argument("--laser-beams", type=count, default=LASER_DEFAULTS["beams"], help="beams per scan")
    g.add_argument("--no-laser-noise", action="store_true", help="exact ranges (no range noise)")


# The laser flags, their LaserConfig fields and defaults (kept here so that parsing imports no numpy).
LASER_FLAGS = (("--laser-range", "range_max"), ("--laser-body", "body"), ("--laser-beams", "beams"))
LASER_DEFAULTS = {"range_max": 3.5, "body": "legs", "beams": 360, "noise": True}


def detector_flags(args) -> list[str]:
    """The sensor flags (tracker and laser) this run moves from their defaults."""
    return _tracker_flags(args) + _laser_flags(args)


def _tracker_flags(args) -> list[str]:
    given = (("--miss-prob", args.miss_prob, 0.0), ("--max-range", args.max_range, None))
    return [flag for flag, value, default in given if value != default]


def _laser_flags(args) -> list[str]:
    moved = [flag for flag, field in LASER_FLAGS if getattr(args, field_dest(flag)) != LASER_DEFAULTS[field]]
    return moved + (["--no-laser-noise"] if args.no_laser_noise else [])


def field_dest(flag: str) -> str:
    return flag.lstrip("-").replace("-", "_")


def detector_config(args):
    from policy.perception.tracker import DetectorConfig  # lazy: the tracker's filterpy and scipy (over a second)

    return DetectorConfig(miss_prob=args.miss_prob, max_range=args.max_range)


def laser_config(args):
    from policy.perception.laser import LaserConfig  # lazy: numpy

    fields = {field: getattr(args, field_dest(flag)) for flag, field in LASER_FLAGS}
    return LaserConfig(**fields, noise=not args.no_laser_noise)


def sensor_config(args):
    """The run's `SensorConfig` from --perception and its sensor's flags."""
    from policy.perception.sensor import SensorConfig  # lazy: as detector_config

    if args.perception == "truth" and (given := _tracker_flags(args)):
        raise UserError(f"{given[0]}: a setting of the tracker's sensor; add --perception tracker")
    if args.perception != "laser" and (given := _laser_flags(args)):
        raise UserError(f"{given[0]}: a setting of the laser; add --perception laser")
    if args.perception == "laser" and (given := _tracker_flags(args)):
        raise UserError(f"{given[0]}: a setting of the tracker perception's centre sensor; the laser's are --laser-*")
    return SensorConfig(args.perception, detector_config(args), laser=laser_config(args))


def sensor_flags(sensor: dict | None) -> list[str]:
    """The command-line flags of a `SensorConfig.to_dict()` (none for the truth): `sensor_config`'s inverse."""
    if not sensor or sensor["perception"] == "truth":
        return []
    if sensor["perception"] == "laser":
        laser = {**LASER_DEFAULTS, **sensor.get("laser", {})}
        out = ["--perception", "laser"]
        for flag, field in LASER_FLAGS:
            if laser[field] != LASER_DEFAULTS[field]:
                out += [flag, "none" if laser[field] is None else str(laser[field])]
        return out + ([] if laser["noise"] else ["--no-laser-noise"])
    d, given = sensor["detector"], (("--max-range", "max_range", None), ("--miss-prob", "miss_prob", 0.0))
    return ["--perception", sensor["perception"]] + [
        a for flag, key, default in given if d[key] != default for a in (flag, str(d[key]))
    ]


def add_backend_args(p) -> None:
    """Where --workers run: this machine's processes, or Ray (`policy.util.executor.Executor`)."""
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local: forked processes on this machine; ray: Ray actors, one CPU each (pip install 'st2orl[ray]'), "
        "the same results",
    )
    p.add_argument("--ray-address", help="ray: a running cluster (HOST:6379 or auto); default: a Ray on this machine")


def executor(args) -> Executor:
    return Executor(args.backend, args.ray_address)
