"""What learned policies see: the same features from the dataset as when acting, and no robot motion."""

import numpy as np
import pytest
import torch

from policy.agents.features import ObsSpec, dataset_robot_history, ego_frames, norm_stats, select
from policy.agents.learned import LearnedPolicy
from policy.crowd.config import CrowdConfig
from policy.crowd.state import CrowdState
from policy.data.collect import collect
from policy.data.dataset import load_dataset


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    path = tmp_path_factory.mktemp("feat") / "d.h5"
    collect(CrowdConfig(), 600, path, progress=False)
    return load_dataset(path)


def _history(ds):
    i = ds.infos
    return dataset_robot_history(i["robot_state"], i["step"], i["episode_id"], ds.actions, 0.25)


class Recorder(torch.nn.Module):
    """An actor that remembers its inputs and stands still."""

    def act(self, x, r):
        self.seen = x.clone()
        return torch.zeros(len(x), 2)


@pytest.mark.parametrize("spec", [ObsSpec(3, False, True, True), ObsSpec(3, True, False, False), ObsSpec(1)])
def test_training_inputs_equal_acting_inputs(ds, spec):
    """Replaying episode 0's states through LearnedPolicy gives exactly the rows the trainer uses."""
    hist, hist2 = _history(ds)
    x, x2 = select(ds.observations, hist, spec), select(ds.next_observations, hist2, spec)
    mean, scale = norm_stats(x, spec)
    rows = np.flatnonzero(ds.infos["episode_id"] == 0)
    actor = Recorder()
    policy = LearnedPolicy(actor, spec, mean, scale)
    policy.reset(1)
    for t in rows:
        robot = ds.infos["robot_state"][t][None].astype(float)
        policy.act(CrowdState(robot, np.zeros((1, 6, 5))), ds.observations[t][None])
        np.testing.assert_allclose(actor.seen[0].numpy(), (x[t] - mean) * scale, atol=1e-5)
    # s' of a row is s of the next row in the same episode: the bootstrap sees what acting sees.
    np.testing.assert_allclose(x2[rows[:-1]], x[rows[1:]], atol=1e-5)


def test_ego_history_removes_the_robots_own_motion():
    """A still crowd seen from a moving robot: raw frames differ, ego frames are identical."""
    rng = np.random.default_rng(0)
    humans = np.column_stack([rng.normal(0, 2, (4, 2)), np.zeros((4, 2)), np.full(4, 0.3)])
    robots = np.array([[0.1 * k, -4 + 0.5 * k, 0.1, 0.5, 0.3, 0, 4, 1, 0] for k in range(3)])
    from policy.crowd.state import joint_state

    obs = np.stack([joint_state(CrowdState(r, humans)) for r in robots])[None].astype(np.float32)
    assert not np.allclose(obs[0, 0], obs[0, 2], atol=1e-3)
    ego = ego_frames(obs, robots[None])
    np.testing.assert_allclose(ego[0, 0], ego[0, 2], atol=1e-5)
    np.testing.assert_allclose(ego[0, 2], obs[0, 2], atol=1e-6)  # the current frame is unchanged


def test_sorting_and_dropped_columns(ds):
    spec = ObsSpec(1)
    hist, _ = _history(ds)
    x = select(ds.observations, hist, spec)
    assert np.all(np.diff(x[:, -1, :, 11], axis=1) >= 0)  # nearest human first
    _, scale = norm_stats(x, spec)
    assert np.all(scale[list(spec.dropped)] == 0) and np.all(scale[[0, 6, 7, 8, 9, 11]] > 0)


def test_rows_not_seen_are_marked_and_only_a_masking_spec_reads_the_mark(ds):
    rng = np.random.default_rng(1)
    humans = np.column_stack([rng.normal(0, 2, (3, 6, 2)).reshape(-1, 2), np.zeros((18, 2)), np.full(18, 0.3)])
    humans, seen = humans.reshape(3, 6, 5), rng.random((3, 6)) < 0.6
    robots = np.array([[0.1 * k, -4 + 0.5 * k, 0.1, 0.5, 0.3, 0, 4, 1, 0] for k in range(3)])
    from policy.crowd.state import HUMAN_RADIUS_COL, RADIUS_SUM_COL, joint_state

    marked, plain = joint_state(CrowdState(robots, humans, seen)), joint_state(CrowdState(robots, humans))
    assert np.all(marked[..., HUMAN_RADIUS_COL] == np.where(seen, 0.3, 0.0))
    assert np.allclose(marked[..., RADIUS_SUM_COL], np.where(seen, 0.6, 0.3))
    cols = [c for c in range(13) if c not in (HUMAN_RADIUS_COL, RADIUS_SUM_COL)]
    assert np.array_equal(marked[..., cols], plain[..., cols])
    obs_m, obs_p = marked[None].astype(np.float32), plain[None].astype(np.float32)
    hist, _ = _history(ds)
    for spec, flags in ((ObsSpec(3), False), (ObsSpec(3, mask_unseen=True), True)):
        mean, scale = norm_stats(select(ds.observations, hist, spec), spec)
        x_m = (select(obs_m, robots[None], spec) - mean) * scale
        x_p = (select(obs_p, robots[None], spec) - mean) * scale
        if not flags:  # a policy trained on the truth reads exactly what it read before
            assert np.array_equal(x_m, x_p)
        else:  # the flag: exactly 0 on a human, 1 on a row not seen (rows are sorted by distance)
            order = np.argsort(obs_m[0, -1, :, 11], kind="stable")
            assert np.array_equal(x_m[0, ..., HUMAN_RADIUS_COL], (~seen[:, order]).astype(np.float32))
            assert np.all(x_p[..., HUMAN_RADIUS_COL] == 0)
