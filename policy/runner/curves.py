"""Learning curves from training logs (`log.jsonl`): validation success and the losses, one figure.

Every trainer's `policy.training.run.Run` appends one JSON object per line: validation rows (they hold
`val_success`) and, for the online trainers, training rows (losses, no `val_success`). The x axis is
the offline trainers' `update`, else the online trainers' env steps (`transitions`). The picked
checkpoint is the one `Run.validate` keeps: the last row whose `val_success` beats every
earlier one (strictly): the first row of the best success.

A group of runs (a seed sweep) is drawn as its mean and a band over the runs (min-max, or +-1 standard
error of the mean); runs whose x points differ are interpolated linearly onto the union of their points
within the range every run covers. Each run's own pick is marked on its own value.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from policy.util.errors import UserError, is_number
from policy.util.io import atomic_write

X_CHOICES = ("auto", "update", "transitions", "episode", "rollouts", "wall_s")
X_AXES = X_CHOICES[1:]
X_LABELS = {
    "update": "gradient updates",
    "transitions": "environment steps",
    "episode": "training episodes",
    "rollouts": "PPO rollouts",
    "wall_s": "wall time (s)",
}
BANDS = ("minmax", "se")
SEED_SUFFIX = re.compile(r"_s\d+$")  # a sweep's run names end in _s<seed> (policy.training.sweep.RunSpec.name)


@dataclass
class RunLog:
    """One training log: its rows in order and where it came from."""

    label: str
    path: Path
    rows: list[dict]

    def x_axis(self, wanted: str = "auto") -> str:
        """`wanted`, or (auto) `update` where the validation rows have it, else `transitions`."""
        val = self.validation()
        if wanted == "auto":
            wanted = "update" if all("update" in r for r in val) else "transitions"
        if not all(is_number(r.get(wanted)) for r in val):
            have = [k for k in X_AXES if all(is_number(r.get(k)) for r in val)]
            raise UserError(
                f"--x {wanted}: {self.path} has no {wanted} in its validation rows; it has {', '.join(have)}"
            )
        return wanted

    def validation(self) -> list[dict]:
        return [r for r in self.rows if "val_success" in r]

    def pick(self) -> int:
        """Index (into `validation()`) of the row `Run.validate` kept: strictly better than all before it."""
        best, index = -1.0, None
        for i, r in enumerate(self.validation()):
            if r["val_success"] > best:
                best, index = r["val_success"], i
        return index

    def success(self, x: str) -> tuple[np.ndarray, np.ndarray]:
        val = self.validation()
        return np.array([r[x] for r in val], float), np.array([r["val_success"] for r in val], float)

    def losses(self, x: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """{name: (x, value)} of every loss the rows hold (`loss` or `*_loss`), in the rows' order. A
        loss logged in several phases (value RL's imitation fit and its RL) is one series per phase."""
        phases: dict[str, set] = {}
        for r in self.rows:
            for k in r:
                if _is_loss(k) and is_number(r[k]):
                    phases.setdefault(k, set()).add(r.get("phase"))
        out: dict[str, tuple[list, list]] = {}
        for r in self.rows:
            for k, ph in phases.items():
                if k in r and is_number(r[k]) and is_number(r.get(x)):
                    name = f"{k} ({r.get('phase')})" if len(ph) > 1 else k
                    xs, ys = out.setdefault(name, ([], []))
                    xs.append(r[x])
                    ys.append(r[k])
        return {name: (np.array(xs, float), np.array(ys, float)) for name, (xs, ys) in out.items()}


@dataclass
class Curve:
    """What one line of the figure draws: one run, or a group of runs (mean and band)."""

    label: str
    runs: list[RunLog] = field(default_factory=list)


def _is_loss(key: str) -> bool:
    return key == "loss" or key.endswith("_loss")


def read_log(path, label: str | None = None) -> RunLog:
    """A training log, refused in one line naming the file when it is missing, not JSON lines, or
    holds no validation row."""
    path = Path(path)
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text file; not a training log (log.jsonl)") from None
    except OSError as e:
        raise UserError(f"{path}: cannot be read ({e.strerror})") from None
    rows = []
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            raise UserError(f"{path}: line {n} is not JSON; not a training log (log.jsonl)") from None
        if not isinstance(row, dict):
            raise UserError(f"{path}: line {n} is not a JSON object; not a training log (log.jsonl)")
        rows.append(row)
    val = [r for r in rows if "val_success" in r]
    if not val:
        raise UserError(f"{path}: no validation row (val_success); not a training log, or its run validated never")
    bad = next((i for i, r in enumerate(val) if not is_number(r["val_success"])), None)
    if bad is not None:
        raise UserError(f"{path}: validation row {bad + 1} has val_success {val[bad]['val_success']!r}, not a number")
    return RunLog(label or log_label(path), path, rows)


def log_label(path: Path) -> str:
    """A run folder's name for its log.jsonl, else the file name without .log.jsonl / .jsonl."""
    if path.name == "log.jsonl":
        return path.resolve().parent.name
    name = path.name
    for suffix in (".log.jsonl", ".jsonl"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return path.stem


def _logs_in(folder: Path) -> list[Path]:
    """A sweep folder's runs: FOLDER/NAME/log.jsonl, else FOLDER/*.jsonl (results/logs/ keeps them so)."""
    logs = sorted(p / "log.jsonl" for p in folder.iterdir() if (p / "log.jsonl").is_file())
    return logs or sorted(p for p in folder.glob("*.jsonl") if p.is_file())


def load_curves(specs: list[str]) -> list[Curve]:
    """One Curve per argument: a log file, a run folder (holding log.jsonl), or a sweep folder whose
    runs are grouped by name without their _s<seed> suffix (one Curve per group)."""
    curves = []
    for spec in specs:
        path = Path(spec)
        if path.is_file():
            curves.append(Curve(log_label(path), [read_log(path)]))
        elif (path / "log.jsonl").is_file():
            curves.append(Curve(path.resolve().name, [read_log(path / "log.jsonl")]))
        elif path.is_dir():
            logs = _logs_in(path)
            if not logs:
                raise UserError(f"{path}: no log.jsonl in it or its subfolders, nor *.jsonl; not a run or sweep folder")
            groups: dict[str, list[RunLog]] = {}
            for log in logs:
                run = read_log(log)
                groups.setdefault(SEED_SUFFIX.sub("", run.label), []).append(run)
            curves += [Curve(name if len(runs) > 1 else runs[0].label, runs) for name, runs in groups.items()]
        else:
            raise UserError(f"{path}: no such file or folder")
    return curves


def mean_band(series: list[tuple[np.ndarray, np.ndarray]], band: str = "minmax"):
    """(x, mean, low, high) of several (x, y) series: on the union of their x within the range all
    cover, each interpolated linearly; the band is min-max or mean +- one standard error."""
    lo, hi = max(x.min() for x, _ in series), min(x.max() for x, _ in series)
    if lo > hi:
        return None
    grid = np.unique(np.concatenate([x[(x >= lo) & (x <= hi)] for x, _ in series]))
    ys = np.stack([np.interp(grid, *_sorted(x, y)) for x, y in series])
    mean = ys.mean(0)
    if band == "minmax":
        return grid, mean, ys.min(0), ys.max(0)
    se = ys.std(0, ddof=1) / math.sqrt(len(ys)) if len(ys) > 1 else np.zeros_like(mean)
    return grid, mean, mean - se, mean + se


def _sorted(x: np.ndarray, y: np.ndarray):
    order = np.argsort(x, kind="stable")
    return x[order], y[order]


def pick_lines(curves: list[Curve], x: str = "auto") -> list[str]:
    """One line per run: its picked validation row."""
    out = []
    for c in curves:
        for run in c.runs:
            ax = run.x_axis(x)
            val = run.validation()
            i = run.pick()
            out.append(
                f"{run.label}: picked {ax} {val[i][ax]:,.6g} (val_success {val[i]['val_success']:.3f}, "
                f"validation {i + 1} of {len(val)}; last {val[-1]['val_success']:.3f})"
            )
    return out


def plot_curves(curves: list[Curve], path, x: str = "auto", band: str = "minmax", title: str = "") -> Path:
    """Validation success on top, one panel per loss below (their scales differ by orders), the x axis
    shared; each curve one colour, its pick(s) a star. Written atomically to `path` (.png/.pdf/.svg)."""
    if band not in BANDS:
        raise UserError(f"--band: unknown {band!r}; choose one of {', '.join(BANDS)}")
    axes_of = {id(run): run.x_axis(x) for c in curves for run in c.runs}
    used = sorted(set(axes_of.values()), key=X_AXES.index)
    if len(used) > 1:
        raise UserError(
            f"these logs count in different units ({' and '.join(used)}); plot them apart, or pass --x with one "
            "they all hold (wall_s)"
        )
    xname = used[0]
    plt = _pyplot()
    from matplotlib.ticker import EngFormatter  # matplotlib: imported to draw only

    loss_names = list(dict.fromkeys(n for c in curves for run in c.runs for n in run.losses(xname)))
    n_panels = 1 + len(loss_names)
    fig, axes = plt.subplots(
        n_panels,
        1,
        figsize=(7.0 if len(curves) <= 3 else 9.5, 3.2 + 1.6 * len(loss_names)),
        dpi=110,
        sharex=True,
        squeeze=False,
        gridspec_kw={"height_ratios": [2.0] + [1.0] * len(loss_names)},
    )
    axes = axes[:, 0]
    colors = plt.get_cmap("tab10")
    try:
        for k, c in enumerate(curves):
            color = colors(k % 10)
            _draw(axes[0], [run.success(xname) for run in c.runs], c, color, band, markers=True)
            for run in c.runs:
                xs, ys = run.success(xname)
                i = run.pick()
                axes[0].plot(xs[i], ys[i], marker="*", ms=13, color=color, mec="black", mew=0.7, zorder=5, ls="none")
                if len(curves) == 1 and len(c.runs) == 1:  # one run: its pick's value beside the star
                    below = dict(xytext=(0, -16), textcoords="offset points", ha="center", fontsize=8)
                    axes[0].annotate(f"{ys[i]:.3f}", (xs[i], ys[i]), **below)
            for ax, name in zip(axes[1:], loss_names):
                series = [run.losses(xname)[name] for run in c.runs if name in run.losses(xname)]
                if series:
                    _draw(ax, series, c, color, band, markers=False)
        top = axes[0]
        top.set_ylabel("validation success")
        top.set_ylim(-0.02, 1.02)
        picked = "picked checkpoint" + (" (each run's)" if any(len(c.runs) > 1 for c in curves) else "")
        top.plot([], [], marker="*", ms=11, color="gray", mec="black", mew=0.7, ls="none", label=picked)
        if any(len(c.runs) > 1 for c in curves):
            what = "min-max" if band == "minmax" else "±1 SE"
            top.fill_between([], [], [], color="gray", alpha=0.25, label=f"mean of seeds, {what} band")
        if len(curves) <= 3:
            top.legend(fontsize=8, loc="best")
        else:  # many curves: beside the panel, not over the late points (where the picks are)
            top.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
        if title:
            top.set_title(title, fontsize=10)
        for ax, name in zip(axes[1:], loss_names):
            ax.set_ylabel(name, fontsize=9)
            if _spans_decades(ax):
                ax.set_yscale("log")
        for ax in axes:
            ax.grid(alpha=0.3)
        axes[-1].set_xlabel(X_LABELS[xname])
        axes[-1].xaxis.set_major_formatter(EngFormatter(sep=""))  # 250k, 1M: env steps run to millions
        fig.align_ylabels(axes)
        fig.tight_layout()
        fmt = Path(path).suffix.lstrip(".").lower()
        atomic_write(path, lambda tmp: fig.savefig(tmp, format=fmt))
    finally:
        plt.close(fig)
    return Path(path)


def _pyplot():
    """matplotlib on its headless backend, imported only to draw: the command line lists this
    module's choices without paying for it."""
    import matplotlib  # heavy: only a command that draws pays for it

    matplotlib.use("Agg")  # no display here or on CI
    import matplotlib.pyplot as plt  # after the backend is set

    return plt


def _draw(ax, series, curve: Curve, color, band: str, markers: bool) -> None:
    if len(series) == 1:
        xs, ys = series[0]
        marker = "." if markers else ("o" if len(xs) == 1 else None)  # a single logged point stays visible
        ax.plot(xs, ys, color=color, lw=1.4, marker=marker, label=curve.label)
        return
    mb = mean_band(series, band)
    if mb is None:  # the runs cover disjoint ranges: each on its own
        for xs, ys in series:
            ax.plot(xs, ys, color=color, lw=1.0, alpha=0.7)
        ax.plot([], [], color=color, label=f"{curve.label} ({len(series)} runs)")
        return
    grid, mean, low, high = mb
    label = f"{curve.label} ({len(series)} runs)"
    ax.plot(grid, mean, color=color, lw=1.6, marker="." if markers else None, label=label)
    ax.fill_between(grid, low, high, color=color, alpha=0.2, lw=0)


def _spans_decades(ax) -> bool:
    """Log scale for a panel whose values are all positive and span over two decades."""
    ys = np.concatenate([line.get_ydata() for line in ax.get_lines()] or [np.array([])])
    return len(ys) > 1 and ys.min() > 0 and ys.max() / ys.min() > 100
