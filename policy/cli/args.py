"""Arguments that several `st2orl` commands share, and their checks (the 2D and PyBullet commands)."""

from __future__ import annotations

import argparse
import sys

from policy.agents.methods import SHIPPED
from policy.cli.flags import add_settings, command_line, count, given, given_flags, metres
from policy.crowd.config import PERCEPTIONS, SCENARIOS, CrowdConfig
from policy.perception.centres import DetectorConfig  # numpy only: the sensor flags are generated from it
from policy.perception.laser import LaserConfig
from policy.util.errors import UserError
from policy.util.executor import BACKENDS, Executor


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows a flag's default unless it has none (None, False) or its help already says it."""

    def _get_help_string(self, action):
        if action.default in (None, False) or "default" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """Every `st2orl` parser: defaults in --help, and a mistake in one line.

    `delegate`: a function (args, namespace) -> (namespace, unknown) that parses in this parser's place
    (`st2orl train` hands its arguments to the parser of --algo's family); `hint`: the help a mistake
    points to, where it is not `PROG --help`."""

    delegate = None
    hint = None

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)  # --help shows defaults
        super().__init__(*args, **kwargs)

    def parse_known_args(self, args=None, namespace=None):
        if self.delegate is None:
            return super().parse_known_args(args, namespace)
        return self.delegate(list(sys.argv[1:] if args is None else args), namespace)

    def error(self, message):  # one line instead of argparse's usage block
        self.exit(2, f"{self.prog}: error: {message} (see {self.hint or self.prog + ' --help'})\n")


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
    add_settings(p, CrowdConfig)
    p.add_argument(
        "--nearest",
        type=count,
        default=None,
        metavar="K",
        help="the policy perceives only the K humans nearest the robot (default: all); among more humans "
        "than it was trained with, K = that count shows it a crowd of the size it knows",
    )
    p.add_argument("--safety-space", type=metres, default=0.2, help="ORCA robot's safety space (m)")


def scenario_config(args) -> CrowdConfig:
    """The world of this run; `--scenario` defaults to the one the checkpoint was trained on."""
    from policy.agents.make import policy_scenario  # lazy: it brings torch, which parsing does not need

    specs = args.policy if isinstance(args.policy, list) else [args.policy]
    scenario = args.scenario or next((s for s in map(policy_scenario, specs) if s), "simple")
    return CrowdConfig(scenario=scenario, **given(args, CrowdConfig))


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
        from policy.perception.sensor import SensorConfig  # lazy: the tracker's filterpy and scipy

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


def add_detector_args(p) -> None:
    """The sensor of tracker perception (`policy.perception.centres.DetectorConfig`) and the laser's
    (`policy.perception.laser.LaserConfig`), their flags generated from the two configs."""
    add_settings(p, DetectorConfig)
    add_settings(
        p.add_argument_group("laser perception (the LDS-01: 360 beams, 0.12-3.5 m, 10 mm / 3.5 % noise)"), LaserConfig
    )


def detector_flags(args) -> list[str]:
    """The sensor flags (tracker and laser) this command line set off their defaults."""
    return given_flags(args, DetectorConfig) + given_flags(args, LaserConfig)


def detector_config(args):
    return DetectorConfig(**given(args, DetectorConfig))


def laser_config(args):
    return LaserConfig(**given(args, LaserConfig))


def sensor_config(args):
    """The run's `SensorConfig` from --perception and its sensor's flags."""
    from policy.perception.sensor import SensorConfig  # lazy: the tracker's filterpy and scipy (over a second)

    centre, laser = given_flags(args, DetectorConfig), given_flags(args, LaserConfig)
    if args.perception == "truth" and centre:
        raise UserError(f"{centre[0]}: a setting of the tracker's sensor; add --perception tracker")
    if args.perception != "laser" and laser:
        raise UserError(f"{laser[0]}: a setting of the laser; add --perception laser")
    if args.perception == "laser" and centre:
        raise UserError(f"{centre[0]}: a setting of the tracker perception's centre sensor; the laser's are --laser-*")
    return SensorConfig(args.perception, detector_config(args), laser=laser_config(args))


def sensor_flags(sensor: dict | None) -> list[str]:
    """The command-line flags of a `SensorConfig.to_dict()` (none for the truth): `sensor_config`'s inverse."""
    if not sensor or sensor["perception"] == "truth":
        return []
    if sensor["perception"] == "laser":
        return ["--perception", "laser", *command_line(LaserConfig, sensor.get("laser", {}))]
    return ["--perception", sensor["perception"], *command_line(DetectorConfig, sensor["detector"])]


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
