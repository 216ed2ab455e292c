"""The batched `Policy` interface every world and every command runs.

A policy acts for N episodes at once. `act(state, obs)` gets the world-frame `CrowdState` of the
running episodes with a leading batch dimension (robot (N, 9), humans (N, H, 5)) and, if it
`uses_obs`, their (N, 3, H, 13) feature stack; it returns (N, 2) world-frame (vx, vy). `reset(n)`
starts n episodes; `keep(mask)` drops the rows whose episodes ended (a recurrent policy drops
their hidden state). Its own module, below every policy kind, so that each kind and the loader that
picks one (policy.agents) import it without importing each other.
"""

from __future__ import annotations

import numpy as np

from policy.crowd.state import CrowdState


class Policy:
    """Base class: a stateless policy needs only `name`, `uses_obs` and `act`."""

    name = "policy"
    uses_obs = True  # False lets the runner skip building the feature stack
    train_transitions = None  # for the paper's Efficiency metric; None for ORCA
    trained_humans = None  # the crowd size a learned policy was trained among (None for ORCA)
    trained_sensor = None  # the SensorConfig dict whose perceived states it was trained on (None: the truth)
    lockstep = 500  # episodes evaluated together: one network forward serves them all
    remembers_rows = ""  # how it keeps state per human row across steps, if it does (row i stays one human)

    def reset(self, n: int) -> None:
        pass

    def attach(self, worlds) -> None:
        """The runner passes the worlds of the rows (a query_env lookahead reads their crowds)."""

    def keep(self, mask: np.ndarray) -> None:
        pass

    def act(self, state: CrowdState, obs: np.ndarray | None) -> np.ndarray:
        raise NotImplementedError


class Wrapper(Policy):
    """A policy around another (`inner`): its description copied, its episode bookkeeping passed on.
    A subclass changes `act` (and the name, if it acts otherwise)."""

    def __init__(self, inner: Policy):
        self.inner = inner
        for name in ("name", "uses_obs", "train_transitions", "trained_humans", "trained_sensor", "lockstep"):
            setattr(self, name, getattr(inner, name))

    def reset(self, n: int) -> None:
        self.inner.reset(n)

    def attach(self, worlds) -> None:
        self.inner.attach(worlds)

    def keep(self, mask: np.ndarray) -> None:
        self.inner.keep(mask)
