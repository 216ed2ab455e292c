"""`--nearest K`: a policy that perceives only the K humans nearest the robot.

A policy trained among 6 or 9 humans meets a denser crowd than its data ever showed: the ST2
encoder's mean over every human's tokens, for one, is diluted by far humans it learnt to weigh
little. Reading the K nearest (K = the trained count) shows it a crowd of the size it knows, the
ones that matter first. The same K rows are taken from every frame of the stack and from the
world-frame state, so a policy that reads the stack and one that reads the state see one crowd.
A policy that keeps state per human row from step to step (DS-RNN's edge RNNs, an exported actor's
own frame stack) would mix humans up as the set changes, and is refused.
"""

from __future__ import annotations

import numpy as np

from policy.agents.base import Policy, Wrapper
from policy.crowd.state import CrowdState
from policy.util.errors import UserError


def nearest_rows(state: CrowdState, k: int) -> np.ndarray:
    """(N, K) indices of each row's K humans nearest the robot now, in their slots' order."""
    d = np.hypot(*(np.asarray(state.humans)[..., a] - np.asarray(state.robot)[:, None, a] for a in (0, 1)))
    return np.sort(np.argsort(d, axis=1, kind="stable")[:, :k], axis=1)


class NearestHumans(Wrapper):
    """Wraps a policy; `act` passes it the K nearest humans of the state and of the frame stack."""

    def __init__(self, inner: Policy, k: int):
        if inner.remembers_rows:
            raise UserError(
                f"--nearest: {inner.name} remembers each human's row from step to step ({inner.remembers_rows}), "
                "and the nearest set changes which human a row holds; run it without --nearest"
            )
        if getattr(inner, "mode", None) == "query_env":
            raise UserError("--nearest: --lookahead query_env asks the world for every human; use --lookahead cv")
        super().__init__(inner)
        self.k = k
        if hasattr(inner, "mode"):  # a value lookahead's, which the commands report
            self.mode = inner.mode

    def act(self, state: CrowdState, obs: np.ndarray | None) -> np.ndarray:
        if np.shape(state.humans)[1] <= self.k:
            return self.inner.act(state, obs)
        rows = nearest_rows(state, self.k)
        humans = np.take_along_axis(np.asarray(state.humans), rows[..., None], axis=1)
        seen = None if state.seen is None else np.take_along_axis(np.asarray(state.seen), rows, axis=1)
        if obs is not None:
            obs = np.take_along_axis(obs, rows[:, None, :, None], axis=2)
        return self.inner.act(CrowdState(state.robot, humans, seen), obs)
