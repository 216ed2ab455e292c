"""`st2orl train` and `st2orl sweep`: the offline and online trainers and grids of them.

`st2orl train` reads --algo first and then only the flags of its family (`family_parser`), generated
from the family's configs. Its imports are lazy, as every command's (`policy.cli`)."""

from __future__ import annotations

import functools
import sys
from pathlib import Path

from policy.agents.methods import LEARNED, METHODS, trained
from policy.cli.args import Parser, add_backend_args, add_threads_arg, executor
from policy.cli.flags import add_settings, count, given
from policy.crowd.config import SCENARIOS, SEED_CAPACITY, CrowdConfig
from policy.util.errors import UserError, check_count


def train_config(args):
    """The config that `st2orl train` runs these arguments with: a TrainConfig (offline), ValueRLConfig
    or PPOConfig, each field the flag generated from it or the field's default."""
    how = METHODS[args.algo].training
    if how == "ppo":
        from policy.algos.ppo import PPOConfig

        return PPOConfig(**given(args, PPOConfig))
    if how == "value":
        from policy.algos.value_rl import ValueRLConfig

        return ValueRLConfig(algo=args.algo, **given(args, ValueRLConfig))
    from policy.agents.features import ObsSpec
    from policy.algos.iql import IQLConfig
    from policy.training.offline import TrainConfig
    from policy.util.threads import DEFAULT_THREADS

    run = given(args, TrainConfig)
    obs = ObsSpec(**given(args, ObsSpec))  # frames: the parser's default is the method's
    learner = given(args, IQLConfig)  # none for bc: its parser has no IQL flags
    if args.actor_lr_decay:
        learner["actor_lr_decay"] = run.get("updates", TrainConfig.updates)
    if args.temporal_pos:
        learner["encoder"] = {"kind": "st2", "frames": obs.frames, "temporal_pos": True}
    threads = args.threads or DEFAULT_THREADS
    return TrainConfig(algo=args.algo, obs=obs, learner=learner, threads=threads, **run)


def cmd_train(args):
    cfg, how = train_config(args), METHODS[args.algo].training
    if how == "offline":
        from policy.training.offline import train

        path = train(cfg, args.dataset, args.out, resume=args.resume, force=args.force, device=args.device)
    elif how == "ppo":
        from policy.training.ppo import train_ppo

        rollout = cfg.n_envs * cfg.n_steps
        if cfg.env_steps % rollout:
            print(
                f"st2orl train: --env-steps {cfg.env_steps:,}: training stops after whole rollouts of {rollout} "
                f"steps, at {-(-cfg.env_steps // rollout) * rollout:,}",
                file=sys.stderr,
            )
        path = train_ppo(cfg, CrowdConfig(scenario=args.scenario), args.out, resume=args.resume, force=args.force)
    else:
        from policy.training.value_rl import train_value

        path = train_value(cfg, CrowdConfig(scenario=args.scenario), args.out, resume=args.resume, force=args.force)
    print(f"best validation checkpoint -> {path}")


def cmd_sweep(args):
    from policy.training.sweep import Sweep, collect_rows, grid, parse_axes, write_tables
    from policy.util.io import check_out_folder
    from policy.util.threads import usable_cores

    specs = grid(args.algo, args.scenarios, args.seeds, parse_axes(args.axis))
    if len({s.name for s in specs}) < len(specs):
        raise UserError("--algo, --seeds and --axis repeat a value: each run needs its own name")
    if any(s < 0 for s in args.seeds):
        raise UserError(f"--seeds: must be >= 0, got {min(args.seeds)}")
    threads, ex = args.threads or 1, executor(args)
    slots = args.slots or max(1, usable_cores() // threads)
    check_count("--slots", slots, 1, None if ex.address else usable_cores())  # a cluster has more cores
    check_count("--episodes", args.episodes, 1, SEED_CAPACITY["test"])
    check_out_folder(Path(args.out))
    sweep = Sweep(specs, args.out, args.data, args.episodes, slots, threads, ex)
    for spec in specs:  # every run's flags checked (and its dataset found) before the first starts
        _, unknown = family_parser(spec.algo).parse_known_args(spec.train_argv(sweep.root, sweep.data, threads)[1:])
        if unknown:
            raise UserError(f"--axis: {_not_a_flag(unknown, spec.algo)}")
        data = sweep.data / f"{spec.scenario}.h5"
        if METHODS[spec.algo].training == "offline" and not data.is_file():
            raise UserError(
                f"--data: {data} does not exist; make it with st2orl collect --scenario {spec.scenario} --out {data}"
            )
    if not args.table_only:
        try:
            sweep.run()
        except KeyboardInterrupt:
            raise KeyboardInterrupt("finished runs are kept; run the same command to continue the others") from None
    print(write_tables(collect_rows(specs, sweep.root), sweep.root, args.scenarios), end="")
    print(f"per-seed rows -> {sweep.root / 'sweep.json'}; table -> {sweep.root / 'table.md'}")


OFFLINE_FRAMES = {"st2orl": 3, "bc": 3, "iql": 1}  # the IQL baseline reads the current frame
FAMILIES = {"offline": "the offline methods", "value": "the value-network methods", "ppo": "the PPO method"}


def parse_train(args: list[str], namespace=None):
    """`st2orl train`'s arguments: --algo first, then the flags of its trainer family alone
    (`family_parser`), so that a flag of another family is unknown rather than refused by hand."""
    peek = Parser(prog="st2orl train", add_help=False, allow_abbrev=False)
    peek.add_argument("--algo", choices=LEARNED, default="st2orl")
    algo = peek.parse_known_args(args)[0].algo
    parser = family_parser(algo)
    namespace, unknown = parser.parse_known_args(args, namespace)
    if unknown:
        parser.error(_not_a_flag(unknown, algo))
    return namespace, unknown


def _not_a_flag(unknown: list[str], algo: str) -> str:
    flag = next((u.split("=")[0] for u in unknown if u.startswith("-")), None)
    if flag is None:
        return f"unrecognized arguments: {' '.join(unknown)}"
    owners = [a for a in LEARNED if flag in family_parser(a)._option_string_actions]
    where = f"a setting of {', '.join(owners)}, not of --algo {algo}" if owners else f"not a flag of --algo {algo}"
    return f"{flag}: {where}"


@functools.cache
def family_parser(algo: str) -> Parser:
    """The parser of `st2orl train --algo ALGO`: the run's flags and those of ALGO's configs."""
    how = METHODS[algo].training
    others = ", ".join(f"`st2orl train --algo {trained(h)[0]} --help`" for h in FAMILIES if h != how)
    p = Parser(
        prog="st2orl train",
        description=f"{FAMILIES[how]} ({', '.join(trained(how))}); the other families' flags: {others}",
    )
    p.hint = f"st2orl train --algo {algo} --help"
    p.add_argument(
        "--algo",
        choices=LEARNED,
        default="st2orl",
        help="; ".join(
            f"{h}: " + ", ".join(f"{m.name} ({m.label})" for m in METHODS.values() if m.training == h) for h in FAMILIES
        ),
    )
    p.add_argument("--out", required=True, help="run folder: log.jsonl, policy.pt (best on validation), resume.pt")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    g.add_argument("--force", action="store_true", help="start over in a non-empty --out")
    g = p.add_argument_group(f"{FAMILIES[how]} (--algo {algo})")
    if how == "offline":
        _offline_flags(g, algo)
        p.set_defaults(actor_lr_decay=False, temporal_pos=False)
    else:
        from policy.algos.ppo import PPOConfig
        from policy.algos.value_rl import ValueRLConfig

        g.add_argument("--scenario", choices=sorted(SCENARIOS), default="simple", help="the 2D world to train in")
        add_settings(g, PPOConfig if how == "ppo" else ValueRLConfig)
        g.add_argument("--device", choices=("cpu",), default="cpu", help="the online methods train on the CPU")
    add_threads_arg(p)
    p.set_defaults(func=cmd_train)
    return p


def _offline_flags(g, algo: str) -> None:
    from policy.agents.features import ObsSpec
    from policy.algos.iql import IQLConfig
    from policy.training.offline import TrainConfig

    g.add_argument(
        "--dataset",
        nargs="+",
        required=True,
        help="FILE.h5 from `st2orl collect`; several of one scenario among different crowd sizes train one "
        "policy on all of them (validated among the first one's crowd)",
    )
    add_settings(g, TrainConfig)
    add_settings(g, ObsSpec, defaults={"frames": OFFLINE_FRAMES[algo]})
    if algo != "bc":
        add_settings(g, IQLConfig)
        g.add_argument(
            "--actor-lr-decay",
            action="store_true",
            help="the actor's learning rate falls to 0 by a cosine over --updates (the IQL authors' schedule; "
            "then --updates cannot grow on --resume)",
        )
    if algo != "iql":  # the IQL baseline's encoder is an MLP of one frame
        g.add_argument(
            "--temporal-pos",
            action="store_true",
            help="ST2: add a learned embedding of each frame's place in the stack (not in the paper, whose "
            "temporal attention and mean cannot tell the frames' order)",
        )
    g.add_argument("--device", choices=("cpu", "cuda"), default="cpu")


def _add_train(sub) -> None:
    p = sub.add_parser(
        "train",
        add_help=False,  # --help is the family parser's
        help="train ST2-ORL, IQL or BC offline on a dataset, or CADRL, LSTM-RL, SARL or "
        "DS-RNN online in the 2D world; selected on validation cases",
    )
    p.delegate = parse_train


def add_commands(sub) -> None:
    _add_train(sub)

    p = sub.add_parser(
        "sweep",
        help="train a grid (methods x scenarios x seeds x any train flag), evaluate every run on the test "
        "cases, and tabulate the mean and 95%% interval across seeds; resumable",
    )
    p.add_argument("--algo", nargs="+", choices=LEARNED, default=["st2orl"], help="methods")
    p.add_argument("--scenarios", nargs="+", choices=sorted(SCENARIOS), default=sorted(SCENARIOS))
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument(
        "--axis",
        action="append",
        default=[],
        metavar="FLAG=V1[,V2...]",
        help="a train flag and its values, one run per value (e.g. --axis tau=0.7,0.8 --axis updates=20000); "
        "repeatable",
    )
    p.add_argument("--out", required=True, help="folder of the runs, sweep.json and table.md")
    p.add_argument("--data", default="data", help="folder of the datasets, SCENARIO.h5 (offline methods)")
    p.add_argument("--episodes", type=count, default=500, help="test cases 0..N-1 of each run's evaluation")
    p.add_argument("--slots", type=count, help="runs at once (default: the usable cores / --threads)")
    p.add_argument("--table-only", action="store_true", help="tabulate the runs that have finished, start none")
    add_backend_args(p)
    add_threads_arg(p)
    p.set_defaults(func=cmd_sweep)
