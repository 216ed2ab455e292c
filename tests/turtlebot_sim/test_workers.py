"""Deploy cases split across worker processes give the same episodes as one process."""

import numpy as np
import pytest

from policy.agents.make import make_policy
from policy.crowd.config import CrowdConfig
from policy.perception.centres import DetectorConfig
from turtlebot_sim.workers import deploy_jobs, evaluate_deploy, run_jobs
from turtlebot_sim.world import DeployConfig

CFG = CrowdConfig(scenario="simple", time_limit=2.5)  # 10 model steps at most


def _same_episodes(a, b):
    for (ea, sa, _), (eb, sb, _) in zip(a, b, strict=True):
        assert (ea.case, ea.seed, ea.event, ea.steps) == (eb.case, eb.seed, eb.event, eb.steps)
        assert np.array_equal(ea.robot_xy, eb.robot_xy)
        assert ea.rewards == eb.rewards and ea.rewards_crowdnav == eb.rewards_crowdnav and ea.d_min == eb.d_min
        assert (sa.track_sq_pos, sa.track_n, sa.model_overlap) == (sb.track_sq_pos, sb.track_n, sb.model_overlap)


@pytest.mark.parametrize("spec", ["orca", "st2orl"])
def test_worker_count_does_not_change_episodes(spec):
    policy = make_policy(spec, CFG)
    # Two deployments interleaved in one queue, tracker with misses (its own rng stream per case).
    truth = DeployConfig()
    tracker = DeployConfig(perception="tracker", detector=DetectorConfig(miss_prob=0.1, max_range=3.5))
    jobs = deploy_jobs(truth, 2, "val") + deploy_jobs(tracker, 2, "val")
    one, _ = run_jobs(jobs, policy, CFG, workers=1, progress=False)
    two, side = run_jobs(jobs, policy, CFG, workers=2, progress=False, meanwhile=lambda stop: "2D rows")
    assert side == "2D rows"
    assert [e.case for e, _, _ in two] == [0, 1, 0, 1]
    _same_episodes(one, two)
    assert sum(e.steps for e, _, _ in one) == 40 and one[2][1].track_n > 0  # all ran to the limit, tracked


def test_evaluate_deploy_with_workers_matches_one(tmp_path):
    policy = make_policy("orca", CFG)
    a = evaluate_deploy(policy, CFG, DeployConfig(), 3, progress=False, phase="val")
    b = evaluate_deploy(policy, CFG, DeployConfig(), 3, progress=False, phase="val", workers=3)
    assert a["cases"] == b["cases"]
    for key in ("success_rate", "collision_rate", "nav_time_s", "reward_crowdnav_g0.99", "min_separation_m"):
        assert a[key] == b[key]
    assert a["cases"][0]["seed"] == 0  # validation seeds
