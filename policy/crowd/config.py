"""Configuration of the 2D crowd world (CrowdNav defaults, paper scenarios)."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

from policy.util.errors import SettingError, UserError
from policy.util.settings import setting

SCENARIOS = {"simple": 6, "complex": 9}  # scenario -> default number of humans (paper, Sec. IV-A)
# Placing N humans costs ~N^2 draws (the spawn rule tries up to 1,000 per human against every other):
# 400 humans took 85 s per case on this project's 2-core machine, so 1,000 take minutes.
MAX_HUMANS = 1000
SFM_MAX_HUMANS = 200  # policy.crowd.social_force's dense pair matrices: 127 MiB at 200 humans
PERCEPTIONS = ("truth", "tracker", "laser")  # what the robot perceives of the humans (policy.perception.sensor)
HUMAN_MODELS = ("orca", "sfm")  # what moves the humans: ORCA (the training crowd) or the social force model


@dataclass(frozen=True)
class CrowdConfig:
    scenario: str = "simple"
    human_num: int | None = setting(
        None,
        f"humans in the crowd (default: the scenario's, {SCENARIOS['simple']} simple and {SCENARIOS['complex']} "
        f"complex; at most {MAX_HUMANS}); a set-based policy reads any number, an MLP (iql) only its own",
        flag="--humans",
    )
    dt: float = 0.25
    time_limit: float = setting(50.0, "seconds")  # longer than CrowdNav's 25 s; see docs/deviations.md
    radius: float = 0.3  # robot and humans
    v_pref: float = 1.0  # the preferred speed of the robot and of every human alike (CrowdNav: 1 m/s for both)
    circle_radius: float = 4.0
    square_width: float = 10.0
    discomfort_dist: float = 0.2
    robot_visible: bool = setting(  # invisible, as in every CrowdNav result and the paper
        False, "humans react to the robot (ORCA: an agent; sfm: a repulsion)"
    )
    human_model: str = setting(  # policy.crowd.crowd (ORCA) or policy.crowd.social_force (sfm)
        "orca",
        "what moves the humans: orca (the training crowd) or sfm (social force, PySocialForce's model and "
        "defaults); the same spawns and goals either way",
        choices=HUMAN_MODELS,
    )
    crowdnav_discomfort: bool = False  # scale the danger reward by 0.5 * dt as CrowdNav does
    # Human ORCA, CrowdNav's orca.py defaults.
    neighbor_dist: float = 10.0
    max_neighbors: int = 10
    time_horizon: float = 5.0
    time_horizon_obst: float = 5.0

    def __post_init__(self):
        if self.scenario not in SCENARIOS:
            raise SettingError(CrowdConfig, "scenario", f"unknown {self.scenario!r}; choose one of {sorted(SCENARIOS)}")
        if self.human_model not in HUMAN_MODELS:
            raise SettingError(
                CrowdConfig, "human_model", f"unknown {self.human_model!r}; choose one of {', '.join(HUMAN_MODELS)}"
            )
        if self.human_num is None:
            object.__setattr__(self, "human_num", SCENARIOS[self.scenario])
        if not isinstance(self.human_num, int) or self.human_num < 1:
            raise SettingError(CrowdConfig, "human_num", f"must be an integer >= 1, got {self.human_num!r}")
        if self.human_num > MAX_HUMANS:
            raise SettingError(
                CrowdConfig,
                "human_num",
                f"at most {MAX_HUMANS} (placing N humans costs ~N^2 draws: minutes per case at "
                f"{MAX_HUMANS}), got {self.human_num}",
            )
        if self.human_model == "sfm" and self.human_num > SFM_MAX_HUMANS:
            raise SettingError(
                CrowdConfig,
                "human_num",
                f"the social-force crowd takes at most {SFM_MAX_HUMANS} (its pair matrices grow as "
                f"humans^3: {self.human_num} would need GiBs), got {self.human_num}",
            )
        for name in (
            "dt",
            "time_limit",
            "radius",
            "v_pref",
            "circle_radius",
            "square_width",
            "neighbor_dist",
            "time_horizon",
            "time_horizon_obst",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise SettingError(CrowdConfig, name, f"must be a finite number > 0, got {value!r}")
        if not (math.isfinite(self.discomfort_dist) and self.discomfort_dist >= 0):
            raise SettingError(CrowdConfig, "discomfort_dist", f"must be >= 0, got {self.discomfort_dist!r}")
        if self.max_neighbors < 1:
            raise SettingError(CrowdConfig, "max_neighbors", f"must be >= 1, got {self.max_neighbors!r}")

    @property
    def max_steps(self) -> int:
        return int(round(self.time_limit / self.dt))

    def to_dict(self) -> dict:
        """Every field, but `human_model` only where it is not ORCA: the configs written before it
        existed (datasets, checkpoints, run identities, metrics) stay exactly what they were."""
        d = dataclasses.asdict(self)
        if d["human_model"] == "orca":
            del d["human_model"]
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict) -> CrowdConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise UserError(f"CrowdConfig: unknown fields {sorted(unknown)}")
        return cls(**d)

    def replace(self, **changes) -> CrowdConfig:
        return dataclasses.replace(self, **changes)


# Seed ranges of CrowdNav's phases: test case i is seed 1000 + i forever.
SEED_OFFSETS = {"val": 0, "test": 1000, "train": 2000}
# val: seeds 0-999 and test: seeds 1000-1999, disjoint, and used by no training episode (2000 and up).
SEED_CAPACITY = {"val": 1000, "test": 1000, "train": 2**31}


def case_seed(phase: str, index: int) -> int:
    if phase not in SEED_OFFSETS:
        raise UserError(f"phase: unknown {phase!r}; choose one of {sorted(SEED_OFFSETS)}")
    if not 0 <= index < SEED_CAPACITY[phase]:
        raise UserError(f"case index: {phase} has cases 0..{SEED_CAPACITY[phase] - 1}, got {index}")
    return SEED_OFFSETS[phase] + index


EPISODES_PER_SEED = 1_000_000  # an online trainer's episode i under --seed s is train case s * 1e6 + i


def train_seed(run_seed: int, episode: int) -> int:
    """The seed of an online trainer's `episode`-th training episode: never a val or test case."""
    return case_seed("train", run_seed * EPISODES_PER_SEED + episode)
