"""An exported policy (`st2orl export`) run by ONNX Runtime behind the same `Policy` interface.

`st2orl evaluate --policy FILE.onnx` then runs it through the one runner, so an export is measured
on the same cases as its checkpoint. It feeds the graph exactly what a robot would: its own last
three world-frame states and the humans at the same steps (eq. 14's padding at the start), or, for
DS-RNN, the state now and its hidden state. A value network's graph returns V; the one-step
lookahead around it is `policy.agents.lookahead`'s, as for a checkpoint.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from policy.agents.base import Policy
from policy.agents.checkpoint import check_matches
from policy.agents.lookahead import ValuePolicy
from policy.agents.methods import ACTOR, METHODS, RECURRENT, VALUE, sensor_name
from policy.crowd.config import MAX_HUMANS, SCENARIOS, CrowdConfig
from policy.crowd.state import FRAMES, CrowdState, seen_radius
from policy.util.errors import UserError, first_line, is_number

METADATA = "st2orl"  # the metadata key that policy.agents.export writes


# what each kind of export is fed and what the loader reads back (policy.agents.export.graph_for)
SIGNATURES = {
    ACTOR: (["robot", "humans"], ["action"]),
    RECURRENT: (["robot", "humans", "hidden"], ["action", "hidden_out"]),
    VALUE: (["joint"], ["value"]),
}
REQUIRED = ("algo", "acting", "env_config", "train_transitions")


class Session:
    """An ONNX Runtime session that pickles as its model's bytes: Ray ships policies to its workers,
    and ORT's own sessions do not pickle (nor may a worker on another node see the file)."""

    def __init__(self, model: bytes, threads: int, path: Path):
        try:
            import onnxruntime as ort  # optional extra; asked here, where an unpickling worker asks too
        except ImportError:
            raise UserError(
                f"--policy {path}: running an ONNX policy needs onnxruntime; pip install 'st2orl[onnx]'"
            ) from None
        self.model, self.threads, self.path = model, threads, path
        opts = ort.SessionOptions()
        opts.intra_op_num_threads, opts.inter_op_num_threads = threads, 1  # the --threads rule
        opts.log_severity_level = 3
        try:
            self.ort = ort.InferenceSession(model, opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # ORT raises its own types for a damaged or foreign file
            raise UserError(f"{path}: not a readable ONNX model ({first_line(e)})") from None

    def __reduce__(self):
        return Session, (self.model, self.threads, self.path)

    def get_inputs(self):
        return self.ort.get_inputs()

    def run(self, names: list[str], feed: dict, width: int) -> list:
        """The named outputs; the first must hold `width` numbers for each of the batch's rows."""
        rows = len(next(iter(feed.values())))
        try:
            out = self.ort.run(names, feed)
        except Exception as e:  # a graph whose shapes or types are not what its metadata promised
            raise UserError(f"--policy {self.path}: the graph failed on its own inputs ({first_line(e)})") from None
        if out[0].size != rows * width:
            raise UserError(
                f"--policy {self.path}: {names[0]!r} came back {list(out[0].shape)} for {rows} rows, not {width} a row"
            )
        return out


def open_session(path: Path, threads: int = 1) -> tuple[Session, dict]:
    """(ONNX Runtime session, the export's description) of an exported policy, or one line saying why not."""
    if not path.is_file():
        raise UserError(f"--policy {path}: no such ONNX file")
    session = Session(path.read_bytes(), threads, path)
    meta = session.ort.get_modelmeta().custom_metadata_map.get(METADATA)
    if meta is None:
        raise UserError(f"{path}: not exported by `st2orl export` (no {METADATA!r} metadata)")
    return session, _description(meta, session, path)


def _description(meta: str, session: Session, path: Path) -> dict:
    """The export's metadata, checked against what the loader needs and what the graph takes."""
    try:
        info = json.loads(meta)
    except ValueError:
        info = None
    if not isinstance(info, dict) or not isinstance(info.get("env_config"), dict):
        raise UserError(f"{path}: its {METADATA!r} metadata is not an export's description; export it again")
    missing = [k for k in REQUIRED if k not in info] + (
        ["gamma"] if info.get("acting") == VALUE and "gamma" not in info else []
    )
    if missing or info.get("acting") not in SIGNATURES:
        raise UserError(
            f"{path}: its {METADATA!r} metadata lacks {', '.join(missing) or 'a known acting kind'}; export it again"
        )
    _check_values(info, path)
    inputs, outputs = SIGNATURES[info["acting"]]
    names = (sorted(i.name for i in session.ort.get_inputs()), {o.name for o in session.ort.get_outputs()})
    if names[0] != sorted(inputs) or not set(outputs) <= names[1]:
        raise UserError(
            f"{path}: an export of kind {info['acting']!r} takes {inputs} and gives {outputs}; "
            f"this graph takes {names[0]} and gives {sorted(names[1])}"
        )
    return info


def _check_values(info: dict, path: Path) -> None:
    """The description's values, by type and range: they size the worlds and the metrics of the run."""
    env = info["env_config"]
    checks = (
        (
            "algo",
            info["algo"],
            isinstance(info["algo"], str) and info["algo"] in METHODS,
            f"one of {', '.join(METHODS)}",
        ),
        ("train_transitions", info["train_transitions"], _count(info["train_transitions"], 0), "a count >= 0"),
        (
            "env_config.scenario",
            env.get("scenario"),
            isinstance(env.get("scenario"), str) and env["scenario"] in SCENARIOS,
            f"one of {', '.join(SCENARIOS)}",
        ),
        (
            "env_config.human_num",
            env.get("human_num"),
            _count(env.get("human_num"), 1, MAX_HUMANS),
            f"a count in 1..{MAX_HUMANS}",
        ),
        *(
            (f"env_config.{k}", env.get(k), is_number(env.get(k)) and env[k] > 0, "a number > 0")
            for k in ("dt", "radius", "v_pref")
        ),
        *(
            ()
            if info["acting"] != VALUE
            else (("gamma", info["gamma"], is_number(info["gamma"]) and 0 < info["gamma"] <= 1, "in (0, 1]"),)
        ),
    )
    for key, value, ok, what in checks:
        if not ok:
            raise UserError(f"{path}: its {METADATA!r} metadata has {key} {value!r}, not {what}; export it again")


def _count(x, low: int, high: float = float("inf")) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and low <= x <= high


class OnnxActor(Policy):
    """An exported offline actor: histories of world-frame states in, the world-frame action out."""

    uses_obs = False
    remembers_rows = "its own frame stack, row by row; its checkpoint (.pt) takes --nearest"

    def __init__(self, session, info: dict):
        self.session, self.train_transitions = session, info["train_transitions"]
        self.name = sensor_name(info["algo"], info.get("sensor"))
        self.trained_sensor = info.get("sensor")
        self.robot = self.humans = None

    def reset(self, n: int) -> None:
        self.robot = self.humans = None

    def keep(self, mask: np.ndarray) -> None:
        self.robot, self.humans = self.robot[mask], self.humans[mask]

    def act(self, state: CrowdState, obs=None) -> np.ndarray:
        robot, humans = np.asarray(state.robot, np.float32), np.array(state.humans, np.float32)
        humans[..., 4] = seen_radius(humans, state.seen)
        if self.robot is None:  # eq. 14: the first state fills every frame
            self.robot = np.repeat(robot[:, None], FRAMES, axis=1)
            self.humans = np.repeat(humans[:, None], FRAMES, axis=1)
        else:
            self.robot = np.concatenate([self.robot[:, 1:], robot[:, None]], axis=1)
            self.humans = np.concatenate([self.humans[:, 1:], humans[:, None]], axis=1)
        (action,) = self.session.run(["action"], {"robot": self.robot, "humans": self.humans}, 2)
        return action.astype(float)


class OnnxRecurrent(Policy):
    """An exported DS-RNN: the state now and one hidden state per row."""

    uses_obs = False
    remembers_rows = "one edge RNN per human row"

    def __init__(self, session, info: dict):
        self.session, self.name, self.train_transitions = session, info["algo"], info["train_transitions"]
        self.size = int(next(i.shape[1] for i in session.get_inputs() if i.name == "hidden"))
        self.hidden = None

    def reset(self, n: int) -> None:
        self.hidden = np.zeros((n, self.size), np.float32)

    def keep(self, mask: np.ndarray) -> None:
        self.hidden = self.hidden[np.asarray(mask, bool)]

    def act(self, state: CrowdState, obs=None) -> np.ndarray:
        feed = {
            "robot": np.asarray(state.robot, np.float32),
            "humans": np.asarray(state.humans, np.float32),
            "hidden": self.hidden,
        }
        action, self.hidden = self.session.run(["action", "hidden_out"], feed, 2)
        return action.astype(float)


class OnnxValueNet:
    """An exported V(joint rows) with the call signature the lookahead uses."""

    def __init__(self, session):
        self.session = session

    def eval(self):
        return self

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        (v,) = self.session.run(["value"], {"joint": x.numpy()}, 1)
        return torch.from_numpy(v)


def onnx_scenario(path: Path) -> str | None:
    try:
        return open_session(path)[1]["env_config"]["scenario"]
    except UserError:
        return None  # load_onnx_policy names the problem


def load_onnx_policy(path: Path, cfg: CrowdConfig, lookahead: str = "cv", threads: int | None = None) -> Policy:
    session, info = open_session(path, threads or torch.get_num_threads())
    check_matches(info, cfg, path, int(info["env_config"]["human_num"]))  # its graph's shapes fix the humans
    if info["acting"] == ACTOR:
        return OnnxActor(session, info)
    if info["acting"] == RECURRENT:
        return OnnxRecurrent(session, info)
    return ValuePolicy(
        OnnxValueNet(session),
        cfg,
        lookahead,
        name=info["algo"],
        train_transitions=info["train_transitions"],
        gamma=info["gamma"],
    )
