"""Optional export of a dataset to Minari (Farama's offline-RL format): `pip install minari`."""
from __future__ import annotations

import os
import warnings

import gymnasium as gym
import numpy as np

from policy.crowd.reward import TIMEOUT
from policy.data.dataset import EVENT_CODES, OfflineDataset
from policy.errors import UserError


def episode_buffers(ds: OfflineDataset) -> list[dict]:
    """Minari episodes: T+1 observations, T actions/rewards/terminations/truncations.

    The last episode is dropped when the capacity cut it (it has no end)."""
    timeouts = ds.infos["event"] == EVENT_CODES[TIMEOUT]
    out = []
    for a, b in ds.complete_episodes():
        out.append(dict(id=len(out), observations=np.concatenate([ds.observations[a:b], ds.next_observations[b - 1:b]]),
                        actions=ds.actions[a:b], rewards=list(ds.rewards[a:b]),
                        terminations=list(ds.terminals[a:b].astype(bool)), truncations=list(timeouts[a:b])))
    return out


def export_minari(ds: OfflineDataset, dataset_id: str, root: str | None = None):
    try:
        import minari
        from minari.data_collector import EpisodeBuffer
    except ImportError:
        raise UserError("export-minari needs minari; install it with `pip install minari`") from None
    if root:
        os.environ["MINARI_DATASETS_PATH"] = str(root)
    obs_space = gym.spaces.Box(-np.inf, np.inf, ds.observations.shape[1:], np.float32)
    act_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    with warnings.catch_warnings():  # minari warns about every optional metadata field left out
        warnings.simplefilter("ignore", UserWarning)
        return minari.create_dataset_from_buffers(
            dataset_id, [EpisodeBuffer(**e) for e in episode_buffers(ds)], observation_space=obs_space, action_space=act_space,
            algorithm_name=f"ORCA (safety space {ds.attrs.get('safety_space')}) + N(0, {ds.attrs['noise_std']})",
            author="st2orl", description=f"st2orl {ds.attrs['scenario']} crowd-navigation dataset, "
                                         f"env config {ds.attrs['env_config']}")
