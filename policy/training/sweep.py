"""`st2orl sweep`: a grid of trainings (methods x scenarios x seeds x any train flag), each run then
evaluated on the test cases, and the table across seeds.

Every run is a plain `st2orl train` in OUT/NAME (its own lock, log, policy.pt and resume.pt), started
as a child process with one torch thread (or, with `--backend ray`, a Ray task), `slots` at a time.
NAME is the method, each axis's flag and value, the scenario and the seed (``st2orl_tau0.7_complex_s2``);
OUT/NAME.cmd holds its exact command and OUT/NAME.out its output. Selection is the trainer's own (best
validation success); the test cases are read only by the evaluation that follows,
`st2orl evaluate --episodes N --json OUT/NAME/test.json`.

Started again, a sweep skips what is done (a training whose OUT/NAME.done holds its command, a
test.json newer than its policy.pt) and resumes an unfinished training from its resume.pt. Ctrl-C,
SIGTERM or SIGHUP reaches every child: each saves and stops, and the same command continues. The children die
with the sweep (Linux's PR_SET_PDEATHSIG), so none writes after it is gone.
"""

from __future__ import annotations

import json
import math
import os
import shlex
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from itertools import product
from pathlib import Path

from policy.agents.methods import METHODS
from policy.util.errors import UserError, is_number
from policy.util.executor import LOCAL
from policy.util.interrupt import CtrlC
from policy.util.io import atomic_write, write_json
from policy.util.pool import die_with

T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}
COLUMNS = (  # a row's key, its label, its format, its scale
    ("success", "Success", "{:.1f}%", 100),
    ("collision", "Collision", "{:.1f}%", 100),
    ("time", "Time", "{:.2f} s", 1),
    ("reward", "Reward", "{:.3f}", 1),
    ("efficiency", "Efficiency", "{:.3f}", 1),
)


@dataclass(frozen=True)
class RunSpec:
    algo: str
    scenario: str
    seed: int
    flags: tuple[tuple[str, str], ...] = ()  # (flag without dashes, value), in the axes' order

    @property
    def label(self) -> str:
        """The method and its flags: the runs that a table row averages over seeds."""
        return "_".join([self.algo, *(f"{k.replace('-', '')}{v}" for k, v in self.flags)])

    @property
    def name(self) -> str:
        return f"{self.label}_{self.scenario}_s{self.seed}"

    def train_argv(self, root: Path, data: Path, threads: int) -> list[str]:
        where = (
            ["--dataset", str(data / f"{self.scenario}.h5")]
            if METHODS[self.algo].training == "offline"
            else ["--scenario", self.scenario]
        )
        flags = [x for k, v in self.flags for x in (f"--{k}", v)]
        out = ["--out", str(root / self.name), "--seed", str(self.seed), "--threads", str(threads)]
        return ["train", "--algo", self.algo, *where, *out, *flags]

    def eval_argv(self, root: Path, episodes: int, threads: int) -> list[str]:
        run = root / self.name
        test = ["--episodes", str(episodes), "--json", str(run / "test.json"), "--threads", str(threads)]
        return ["evaluate", "--policy", str(run / "policy.pt"), "--scenario", self.scenario, *test]


def parse_axes(axes: list[str]) -> list[tuple[str, list[str]]]:
    """["tau=0.7,0.8", "updates=5000"] -> [("tau", ["0.7", "0.8"]), ("updates", ["5000"])]."""
    out = []
    for axis in axes:
        key, sep, values = axis.partition("=")
        key = key.strip().lstrip("-")
        if not (sep and key and values) or any(not v for v in values.split(",")):
            raise UserError(f"--axis {axis!r}: expected FLAG=V1[,V2...], for example --axis tau=0.7,0.8")
        if key in ("algo", "seed", "out", "dataset", "scenario", "threads", "resume", "force"):
            raise UserError(f"--axis {key}: the sweep sets --{key} itself; use --algo, --scenarios or --seeds")
        out.append((key, values.split(",")))
    return out


def grid(algos, scenarios, seeds, axes: list[tuple[str, list[str]]]) -> list[RunSpec]:
    keys = [k for k, _ in axes]
    return [
        RunSpec(algo, scenario, seed, tuple(zip(keys, values)))
        for algo, *values in product(algos, *(v for _, v in axes))
        for seed in seeds
        for scenario in scenarios
    ]


def _command(argv: list[str]) -> str:
    return shlex.join(["st2orl", *argv])


class Sweep:
    def __init__(self, specs: list[RunSpec], root, data, episodes: int, slots: int, threads: int = 1, executor=LOCAL):
        self.specs, self.root, self.data = specs, Path(root), Path(data)
        self.episodes, self.slots, self.threads, self.executor = episodes, slots, threads, executor

    def beside(self, spec: RunSpec, ext: str) -> Path:
        """OUT/NAME.cmd, .done and .out (not with_suffix: a name may hold a dot, as tau0.7 does)."""
        return self.root / f"{spec.name}{ext}"

    def steps(self, spec: RunSpec) -> list[list[str]]:
        """What is left of this run: its training, its evaluation, both or neither."""
        run = self.root / spec.name
        train = spec.train_argv(self.root, self.data, self.threads)
        done = self.beside(spec, ".done")
        todo = []
        if not (done.exists() and done.read_text().strip() == _command(train)):
            todo.append(train + (["--resume"] if (run / "resume.pt").exists() else []))
        test, ckpt = run / "test.json", run / "policy.pt"
        if todo or not (test.exists() and ckpt.exists() and test.stat().st_mtime >= ckpt.stat().st_mtime):
            todo.append(spec.eval_argv(self.root, self.episodes, self.threads))
        return todo

    def run(self) -> None:
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise UserError(f"--out {self.root}: cannot create it ({e.strerror}); pick another --out") from None
        queue = [(spec, self.steps(spec)) for spec in self.specs]
        queue = [(spec, todo) for spec, todo in queue if todo]
        print(f"sweep: {len(self.specs)} runs in {self.root}, {len(queue)} with work left, {self.slots} at a time")
        running: list[tuple] = []  # (the child: a Popen or a RemoteCommand, its spec, its steps left)
        with CtrlC() as stop:
            try:
                while queue or running:
                    while queue and len(running) < self.slots and not stop.hit:
                        spec, todo = queue.pop(0)
                        running.append((self._start(spec, todo[0]), spec, todo))
                    time.sleep(0.5)
                    if stop.hit:
                        raise KeyboardInterrupt
                    for entry in list(running):
                        proc, spec, todo = entry
                        if proc.poll() is None:
                            continue
                        running.remove(entry)
                        if proc.returncode != 0:
                            raise UserError(
                                f"sweep: {_command(todo[0])} failed (exit {proc.returncode}); its output is in "
                                f"{self.beside(spec, '.out')}"
                            )
                        self._finished(spec, todo.pop(0))
                        if todo:
                            running.append((self._start(spec, todo[0]), spec, todo))
            except BaseException:
                for proc, _, _ in running:  # each child saves and stops on SIGINT; then wait for it
                    proc.send_signal(signal.SIGINT)
                for proc, _, _ in running:
                    proc.wait()
                raise
            finally:
                self.executor.close()

    def _start(self, spec: RunSpec, argv: list[str]):
        if argv[0] == "train":
            atomic_write(self.beside(spec, ".cmd"), lambda tmp: tmp.write_text(_command(argv) + "\n"))
        print(f"{time.strftime('%H:%M:%S')} {spec.name}: {_command(argv)}", flush=True)
        argv = [sys.executable, "-m", "policy", *argv]
        if self.executor.parallel:  # a Ray task with the run's CPUs; OUT must be a folder every node sees
            env = {"OMP_NUM_THREADS": str(self.threads)}
            gpus = 1 if ("device", "cuda") in spec.flags else 0  # --axis device=cuda: Ray places it on a GPU
            return self.executor.remote_command(argv, self.beside(spec, ".out"), env, self.threads, gpus)
        env = {**os.environ, "OMP_NUM_THREADS": str(self.threads)}
        parent = os.getpid()
        with open(self.beside(spec, ".out"), "a") as log:  # the child's progress bars and messages
            return subprocess.Popen(
                argv,
                stdout=log,
                stderr=subprocess.STDOUT,
                env=env,
                preexec_fn=lambda: die_with(parent),  # in the child, before exec
                start_new_session=True,  # a terminal's Ctrl-C reaches the sweep, which passes it on once
            )

    def _finished(self, spec: RunSpec, argv: list[str]) -> None:
        run = self.root / spec.name
        if argv[0] == "train":
            train = [a for a in argv if a != "--resume"]
            atomic_write(self.beside(spec, ".done"), lambda tmp: tmp.write_text(_command(train) + "\n"))
            return
        m = json.loads((run / "test.json").read_text())
        print(f"{time.strftime('%H:%M:%S')} {spec.name}: test success {m['success_rate']:.3f}", flush=True)


def seed_row(run: Path, seed: int) -> dict:
    """One seed's test numbers and the validation point its policy.pt was selected at."""
    path = run / "test.json"
    try:
        m = json.loads(path.read_text())
        row = {
            "seed": seed,
            "success": m["success_rate"],
            "collision": m["collision_rate"],
            "time": m["nav_time_s"],
            "reward": m["reward_crowdnav_g0.99"],
            "efficiency": m["efficiency"],
        }
        wrong = next((k for k, v in row.items() if not (v is None or is_number(v))), None)
        if wrong:
            raise TypeError(f"{wrong} is not a number")
        path = run / "log.jsonl"
        log = [json.loads(x) for x in path.read_text().splitlines()]
        best = max(log, key=lambda r: r.get("val_success", -1.0))  # what policy.pt holds: the first best
    except (ValueError, KeyError, TypeError, AttributeError, OSError) as e:  # truncated, hand-edited, a folder
        why = f"no {e}" if isinstance(e, KeyError) else (str(e) if isinstance(e, TypeError) else type(e).__name__)
        raise UserError(f"{path}: not a finished run's file ({why}); delete {run} and run the sweep again") from None
    return {
        **row,
        "selected_at": {k: best[k] for k in ("update", "episode", "env_steps") if k in best},
        "val_success": best.get("val_success"),
    }


def collect_rows(specs: list[RunSpec], root: Path) -> dict:
    """{label: {scenario: [seed rows]}} of the runs with a test.json."""
    per: dict = {}
    for spec in specs:
        run = Path(root) / spec.name
        if (run / "test.json").exists():
            per.setdefault(spec.label, {}).setdefault(spec.scenario, []).append(seed_row(run, spec.seed))
    return per


def mean_interval(xs: list[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95% t-interval across seeds (nan for one seed)."""
    n = len(xs)
    mean = sum(xs) / n
    if n < 2:
        return mean, math.nan
    sd = math.sqrt(sum((x - mean) ** 2 for x in xs) / (n - 1))
    return mean, T975.get(n - 1, 1.96) * sd / math.sqrt(n)


def seed_table(per: dict, scenario: str, labels: dict | None = None) -> list[str]:
    """Markdown: one row per method, every column's mean ± 95% interval over seeds, then each seed's success."""
    lines = [
        f"| {scenario} | " + " | ".join(c[1] for c in COLUMNS) + " | seeds | per seed: Success |",
        "|---" * (len(COLUMNS) + 3) + "|",
    ]
    for label, by_scenario in per.items():
        rows = by_scenario.get(scenario, [])
        if not rows:
            continue
        cells = []
        for key, _, fmt, scale in COLUMNS:
            xs = [r[key] * scale for r in rows if r[key] is not None]
            if not xs:
                cells.append("-")
                continue
            mean, half = mean_interval(xs)
            interval = "" if math.isnan(half) else f" ± {fmt.format(half).rstrip('%').removesuffix(' s')}"
            cells.append(fmt.format(mean) + interval)  # one seed: no interval
        seeds = ", ".join(f"{r['success']:.1%} (s{r['seed']})" for r in rows)
        name = (labels or {}).get(label, label)
        lines.append(f"| {name} | {' | '.join(cells)} | {len(rows)} | {seeds} |")
    return lines


def write_tables(per: dict, root: Path, scenarios) -> str:
    """OUT/sweep.json (per-seed rows) and OUT/table.md; returns the table."""
    write_json(Path(root) / "sweep.json", per)
    text = "\n\n".join("\n".join(seed_table(per, s)) for s in scenarios) + "\n"
    atomic_write(Path(root) / "table.md", lambda tmp: tmp.write_text(text))
    return text
