"""`st2orl train` and `st2orl sweep`: the offline and online trainers and grids of them.

Its imports are lazy, as every command's (`policy.cli`)."""

from __future__ import annotations

import sys
from pathlib import Path

from policy.agents.methods import LEARNED, METHODS, trained
from policy.cli.args import Parser, add_backend_args, add_threads_arg, count, executor
from policy.crowd.config import SCENARIOS, SEED_CAPACITY, CrowdConfig
from policy.util.errors import UserError, check_count

ONLINE, PPO_ALGOS = trained("value"), trained("ppo")


def cmd_train(args):
    if args.algo in ONLINE + PPO_ALGOS:
        return _train_online(args)
    from policy.agents.features import ObsSpec
    from policy.training.offline import TrainConfig, train
    from policy.util.threads import DEFAULT_THREADS

    if args.dataset is None:
        raise UserError(f"--algo {args.algo} learns offline: give --dataset FILE.h5 (from `st2orl collect`)")
    online_only = [
        f
        for f, v in (
            ("--episodes", args.episodes),
            ("--il-episodes", args.il_episodes),
            ("--train-batches", args.train_batches),
            ("--lookahead", args.lookahead),
            ("--scenario", args.scenario),
            ("--env-steps", args.env_steps),
        )
        if v is not None
    ]
    if online_only:
        raise UserError(
            f"{online_only[0]}: a setting of the online methods ({', '.join(ONLINE + PPO_ALGOS)}); "
            f"--algo {args.algo} takes its scenario from --dataset"
        )
    frames = args.frames or (1 if args.algo == "iql" else 3)  # the IQL baseline reads the current frame
    obs = ObsSpec(
        frames=frames, robot_velocity=args.robot_velocity, ego_history=not args.raw_history, mask_unseen=args.perceived
    )
    updates = 20_000 if args.updates is None else args.updates
    learner = {
        k: v
        for k, v in (
            ("beta", args.beta),
            ("tau", args.tau),
            ("gamma", args.gamma),
            ("exp_clip", args.exp_clip),
            ("actor_lr_decay", updates if args.actor_lr_decay else None),
        )
        if v is not None
    }
    if learner and args.algo == "bc":  # --actor-ema applies to BC too
        raise UserError(f"--{next(iter(learner)).replace('_', '-')}: an IQL setting; --algo bc has none")
    if args.temporal_pos:
        if args.algo == "iql":
            raise UserError("--temporal-pos: a setting of the ST2 encoder; --algo iql reads one frame with an MLP")
        learner["encoder"] = {"kind": "st2", "frames": frames, "temporal_pos": True}
    given = {
        k: v
        for k, v in (
            ("eval_every", args.eval_every),
            ("eval_cases", args.eval_cases),
            ("actor_ema", args.actor_ema),
            ("also_true", args.also_true or None),
            ("augment", args.augment),
        )
        if v is not None
    }
    cfg = TrainConfig(
        algo=args.algo,
        seed=args.seed,
        updates=updates,
        obs=obs.to_dict(),
        learner=learner,
        threads=args.threads or DEFAULT_THREADS,
        **given,
    )
    path = train(cfg, args.dataset, args.out, resume=args.resume, force=args.force, device=args.device)
    print(f"best validation checkpoint -> {path}")


def _train_online(args):
    offline_only = [
        f
        for f, v in (
            ("--dataset", args.dataset),
            ("--updates", args.updates),
            ("--actor-ema", args.actor_ema),
            ("--frames", args.frames),
            ("--beta", args.beta),
            ("--tau", args.tau),
            ("--exp-clip", args.exp_clip),
            ("--augment", args.augment),
        )
        if v is not None
    ]
    offline_only += [
        f
        for f, v in (
            ("--robot-velocity", args.robot_velocity),
            ("--raw-history", args.raw_history),
            ("--actor-lr-decay", args.actor_lr_decay),
            ("--temporal-pos", args.temporal_pos),
            ("--perceived", args.perceived),
            ("--also-true", args.also_true),
        )
        if v
    ]
    if offline_only:
        raise UserError(
            f"{offline_only[0]}: a setting of the offline methods; --algo {args.algo} "
            "collects its own experience (give --scenario)"
        )
    if args.device != "cpu":
        raise UserError(f"--device {args.device}: the online methods train on cpu")
    value_only = (
        ("--episodes", args.episodes),
        ("--il-episodes", args.il_episodes),
        ("--train-batches", args.train_batches),
        ("--lookahead", args.lookahead),
    )
    ppo_only = (("--env-steps", args.env_steps),)
    wrong = [f for f, v in (ppo_only if args.algo in ONLINE else value_only) if v is not None]
    if wrong:
        kind = f"value-network methods ({', '.join(ONLINE)})" if args.algo in PPO_ALGOS else "PPO method (dsrnn)"
        raise UserError(f"{wrong[0]}: a setting of the {kind}, not of --algo {args.algo}")
    env = CrowdConfig(scenario=args.scenario or "simple")
    if args.algo in PPO_ALGOS:
        from policy.algos.ppo import PPOConfig
        from policy.training.ppo import train_ppo

        given = {
            k: v
            for k, v in (
                ("env_steps", args.env_steps),
                ("eval_every", args.eval_every),
                ("eval_cases", args.eval_cases),
                ("gamma", args.gamma),
            )
            if v is not None
        }
        ppo = PPOConfig(seed=args.seed, **given)
        rollout = ppo.n_envs * ppo.n_steps
        if ppo.env_steps % rollout:
            print(
                f"st2orl train: --env-steps {ppo.env_steps:,}: training stops after whole rollouts of {rollout} "
                f"steps, at {-(-ppo.env_steps // rollout) * rollout:,}",
                file=sys.stderr,
            )
        path = train_ppo(ppo, env, args.out, resume=args.resume, force=args.force)
    else:
        from policy.algos.value_rl import ValueRLConfig
        from policy.training.value_rl import train_value

        given = {
            k: v
            for k, v in (
                ("rl_episodes", args.episodes),
                ("il_episodes", args.il_episodes),
                ("train_batches", args.train_batches),
                ("eval_every", args.eval_every),
                ("eval_cases", args.eval_cases),
                ("lookahead", args.lookahead),
                ("gamma", args.gamma),
            )
            if v is not None
        }
        path = train_value(
            ValueRLConfig(algo=args.algo, seed=args.seed, **given), env, args.out, resume=args.resume, force=args.force
        )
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
    parser = Parser(prog="st2orl")
    _add_train(parser.add_subparsers(dest="command", required=True, parser_class=Parser))
    for spec in specs:  # every run's flags checked (and its dataset found) before the first starts
        _, unknown = parser.parse_known_args(spec.train_argv(sweep.root, sweep.data, threads))
        if unknown:
            raise UserError(f"--axis: st2orl train has no {unknown[0]}")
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


def _add_train(sub) -> None:
    p = sub.add_parser(
        "train",
        help="train ST2-ORL, IQL or BC offline on a dataset, or CADRL, LSTM-RL, SARL or "
        "DS-RNN online in the 2D world; selected on validation cases",
    )
    p.add_argument(
        "--algo",
        choices=LEARNED,
        default="st2orl",
        help="; ".join(
            f"{how}: " + ", ".join(f"{m.name} ({m.label})" for m in METHODS.values() if m.training == how)
            for how in ("offline", "value", "ppo")
        ),
    )
    p.add_argument("--out", required=True, help="run folder: log.jsonl, policy.pt (best on validation), resume.pt")
    p.add_argument("--seed", type=int, default=0, help="network initialisation and sampling")
    p.add_argument(
        "--eval-every",
        type=count,
        help="between validation runs: updates offline "
        "(default 2500), RL episodes for the value methods (default 1000), env steps for dsrnn "
        "(default 50000)",
    )
    p.add_argument(
        "--eval-cases",
        type=count,
        help="validation cases 0..N-1 (seeds 0..N-1, never a test case or a training episode) behind each "
        "selection (default 500 offline, 100 online)",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    g.add_argument("--force", action="store_true", help="start over in a non-empty --out")
    g = p.add_argument_group("offline methods")
    g.add_argument(
        "--dataset",
        nargs="+",
        help="FILE.h5 from `st2orl collect`; several of one scenario among different crowd sizes train one "
        "policy on all of them (validated among the first one's crowd)",
    )
    g.add_argument("--updates", type=count, help="gradient updates (batch 128; default 20000)")
    g.add_argument(
        "--frames", type=int, choices=(1, 2, 3), help="frames of the stack the policy sees (default: 3, and 1 for iql)"
    )
    g.add_argument(
        "--robot-velocity",
        action="store_true",
        help="let the policy see the robot's own velocity "
        "(it then copies its previous action; see docs/learning_notes.md)",
    )
    g.add_argument(
        "--raw-history",
        action="store_true",
        help="past frames relative to the past robot positions (the paper's stack) instead of the current one",
    )
    g.add_argument(
        "--temporal-pos",
        action="store_true",
        help="ST2: add a learned embedding of each frame's place in the stack (not in the paper, whose "
        "temporal attention and mean cannot tell the frames' order)",
    )
    g.add_argument(
        "--perceived",
        action="store_true",
        help="learn from what the dataset's sensor showed (a dataset from `collect --perception tracker`), "
        "ignore the humans it did not see, and validate through that sensor",
    )
    g.add_argument(
        "--also-true",
        action="store_true",
        help="with --perceived: learn from the true stacks too (every transition twice: as the sensor "
        "showed it and as it was)",
    )
    g.add_argument(
        "--augment",
        choices=("none", "mirror"),
        help="mirror: each batch row mirrored about the robot->goal axis with probability 1/2 (the crowd moves "
        "mirror-equivariantly and the reward reads distances only: a mirrored transition is one of the same world)",
    )
    g.add_argument("--beta", type=float, help="IQL inverse temperature (default: the paper's 100)")
    g.add_argument("--tau", type=float, help="IQL expectile (default: the paper's 0.8)")
    g.add_argument(
        "--gamma",
        type=float,
        help="discount per second of travel (one step of dt discounts gamma ** (dt * v_pref), CrowdNav's rule); "
        "defaults: 0.9 for the offline methods (the paper's) and the value methods (CrowdNav's), "
        "0.99 ** 4 = 0.961 for dsrnn (the authors' 0.99 per 0.25 s step)",
    )
    g.add_argument("--exp-clip", type=float, help="clip of exp(beta * advantage) (default 100, as CORL)")
    g.add_argument(
        "--actor-lr-decay",
        action="store_true",
        help="IQL: the actor's learning rate falls to 0 by a "
        "cosine over --updates (the IQL authors' schedule; then --updates cannot grow on --resume)",
    )
    g.add_argument(
        "--actor-ema",
        type=float,
        help="validate and ship an exponential moving average of the "
        "actor's weights with this decay (e.g. 0.999; default: the trained weights)",
    )
    g.add_argument("--device", choices=("cpu", "cuda"), default="cpu")
    g = p.add_argument_group("online methods (their authors' schedules by default)")
    g.add_argument("--scenario", choices=sorted(SCENARIOS), help="the 2D world to train in (default simple)")
    g.add_argument("--episodes", type=count, help="RL episodes after imitation (default 10000)")
    g.add_argument("--il-episodes", type=count, help="ORCA demonstration episodes (default 3000)")
    g.add_argument("--train-batches", type=count, help="value updates (batch 100) after each RL episode (default 100)")
    g.add_argument(
        "--lookahead",
        choices=("query_env", "cv"),
        help="how the lookahead predicts the humans "
        "in training: the world's true next step (default, CrowdNav's) or constant velocity",
    )
    g.add_argument(
        "--env-steps",
        type=count,
        help="dsrnn: environment transitions to train for (default 1000000, the paper's budget)",
    )
    add_threads_arg(p)
    p.set_defaults(func=cmd_train)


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
