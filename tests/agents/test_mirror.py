"""`train --augment mirror`: a mirrored row is the row of the mirrored scene, and the pipeline around
the network commutes with the mirror (an equivariant actor gives the mirrored action)."""

import numpy as np
import torch

from policy.agents.features import LATERAL_COLS, ObsSpec, mirrored, norm_stats, select
from policy.agents.learned import LearnedPolicy
from policy.crowd.state import POS, CrowdState, FrameStack, joint_state

SPEC = ObsSpec(frames=3)


def _episode(rng, steps=3, humans=5):
    """Three frames of a moving robot (goal fixed) among moving humans: robots (3, 9), humans (3, H, 5)."""
    goal = rng.uniform(-4, 4, 2)
    robot = np.array([rng.uniform(-4, 4), rng.uniform(-4, 4), 0, 0, 0.3, *goal, 1.0, 0.0])
    robots, crowd = [], []
    h = np.column_stack([rng.uniform(-4, 4, (humans, 2)), rng.normal(0, 0.5, (humans, 2)), np.full(humans, 0.3)])
    for _ in range(steps):
        v = rng.normal(0, 0.5, 2)
        robot = robot.copy()
        robot[0:2] += v * 0.25
        robot[2:4] = v
        h = h.copy()
        h[:, :2] += h[:, 2:4] * 0.25
        robots.append(robot)
        crowd.append(h)
    return np.stack(robots), np.stack(crowd)


def _mirror_scene(robots, crowd):
    """The world mirrored about the line through the current robot position and the goal."""
    p, d = robots[-1, POS], robots[-1, 5:7] - robots[-1, POS]
    d = d / np.linalg.norm(d)
    refl = 2 * np.outer(d, d) - np.eye(2)
    point = lambda xy: p + (xy - p) @ refl.T  # noqa: E731
    r, h = robots.copy(), crowd.copy()
    r[:, 0:2], r[:, 2:4] = point(robots[:, 0:2]), robots[:, 2:4] @ refl.T
    h[..., 0:2], h[..., 2:4] = point(crowd[..., 0:2]), crowd[..., 2:4] @ refl.T
    return r, h, refl


def _stack(robots, crowd):
    frames = FrameStack()
    obs = frames.reset(joint_state(CrowdState(robots[0], crowd[0])))
    for t in range(1, len(robots)):
        obs = frames.push(joint_state(CrowdState(robots[t], crowd[t])))
    return obs[None].copy()


def test_a_mirrored_row_is_the_row_of_the_mirrored_scene():
    rng = np.random.default_rng(0)
    for _ in range(5):
        robots, crowd = _episode(rng)
        mr, mh, _ = _mirror_scene(robots, crowd)
        x = select(_stack(robots, crowd), robots[None], SPEC)
        xm = select(_stack(mr, mh), mr[None], SPEC)
        mean, scale = norm_stats(np.concatenate([x, xm]), SPEC)
        expected = (xm - mean) * scale
        np.testing.assert_allclose(mirrored((x - mean) * scale, mean, scale), expected, atol=1e-4)
        # and the mirror moved something: the scene is not its own mirror
        assert np.abs((x - mean) * scale - expected).max() > 0.1


def test_mirrored_works_on_tensors_and_leaves_its_input():
    x = torch.randn(4, 3, 5, 13)
    mean, scale = torch.randn(13), torch.rand(13)
    before = x.clone()
    out = mirrored(x, mean, scale)
    torch.testing.assert_close(x, before)
    torch.testing.assert_close(mirrored(out, mean, scale), x)  # an involution
    others = [c for c in range(13) if c not in LATERAL_COLS]
    torch.testing.assert_close(out[..., others], x[..., others])


class Equivariant(torch.nn.Module):
    """f_sym(x) = (f(x) + M f(M x)) / 2 for a random MLP f: a mirror-equivariant actor."""

    def __init__(self, mean, scale):
        super().__init__()
        torch.manual_seed(0)
        self.f = torch.nn.Sequential(
            torch.nn.Flatten(), torch.nn.LazyLinear(32), torch.nn.Tanh(), torch.nn.Linear(32, 2)
        )
        self.mean, self.scale = torch.as_tensor(mean), torch.as_tensor(scale)

    def act(self, x, r):
        flip = torch.tensor([1.0, -1.0])
        return (self.f(x) + self.f(mirrored(x, self.mean, self.scale)) * flip) / 2


def test_an_equivariant_actor_acts_mirrored_on_the_mirrored_scene():
    """Mirroring in the features equals mirroring in the world: goal-frame rotation in, out, and the robot's
    history of the ego frames all commute with it."""
    rng = np.random.default_rng(1)
    robots, crowd = _episode(rng)
    mr, mh, refl = _mirror_scene(robots, crowd)
    stacks = [select(_stack(a, b), a[None], SPEC) for a, b in ((robots, crowd), (mr, mh))]
    mean, scale = norm_stats(np.concatenate(stacks), SPEC)
    actions = []
    for r, h in ((robots, crowd), (mr, mh)):
        policy = LearnedPolicy(Equivariant(mean, scale), SPEC, mean, scale)
        policy.reset(1)
        frames = FrameStack()
        obs = frames.reset(joint_state(CrowdState(r[:1], h[:1])))
        for t in range(len(r)):
            if t:
                obs = frames.push(joint_state(CrowdState(r[t : t + 1], h[t : t + 1])))
            a = policy.act(CrowdState(r[t : t + 1], h[t : t + 1]), obs)
        actions.append(a[0])
    assert np.linalg.norm(actions[0]) > 1e-3
    np.testing.assert_allclose(actions[1], refl @ actions[0], atol=1e-5)


def test_the_sampler_mirrors_about_half_the_rows_and_their_actions(tmp_path):
    from policy.crowd.config import CrowdConfig
    from policy.data.collect import collect
    from policy.data.dataset import load_dataset
    from policy.training.offline import Batches, TrainConfig
    from policy.util.errors import UserError

    collect(CrowdConfig(human_num=3), 400, tmp_path / "d.h5", progress=False)
    ds = [load_dataset(tmp_path / "d.h5")]
    plain, aug = (Batches(ds, CrowdConfig(human_num=3), SPEC, "cpu", augment=a) for a in ("none", "mirror"))
    b0, b1 = plain.sample(512, np.random.default_rng(3)), aug.sample(512, np.random.default_rng(3))  # same rows
    lateral = b0["a"][:, 1].abs() > 1e-6  # a row with no lateral action cannot show its flip there
    flipped = lateral & ~torch.isclose(b0["a"][:, 1], b1["a"][:, 1])
    assert 0.4 < flipped.float().mean() < 0.6
    torch.testing.assert_close(b1["a"][flipped, 1], -b0["a"][flipped, 1])
    m, s = aug._mean, aug._scale
    for key in ("x", "x2"):
        torch.testing.assert_close(b1[key][flipped], mirrored(b0[key][flipped], m, s))
        torch.testing.assert_close(b1[key][lateral & ~flipped], b0[key][lateral & ~flipped])
    torch.testing.assert_close(b1["rew"], b0["rew"])
    try:
        TrainConfig(augment="flip")
    except UserError as e:
        assert str(e).startswith("TrainConfig.augment: unknown 'flip'")  # the field; the CLI says it as --augment
    else:
        raise AssertionError("an unknown augmentation was accepted")
