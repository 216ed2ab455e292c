import numpy as np
import pytest

from policy.crowd.state import CrowdState, FrameStack, joint_state, stack_frames


def robot(px=0.0, py=0.0, vx=0.0, vy=0.0, gx=0.0, gy=4.0, r=0.3):
    return np.array([px, py, vx, vy, r, gx, gy, 1.0, 0.0])


def test_goal_straight_up_rotates_by_90_degrees():
    # Goal along +y: the robot frame's x axis is world +y, its y axis world -x.
    humans = np.array([[1.0, 2.0, 0.5, 0.0, 0.3]])
    row = joint_state(CrowdState(robot(vx=0.0, vy=0.8), humans))[0]
    np.testing.assert_allclose(row[:6], [4.0, 1.0, 0.0, 0.3, 0.8, 0.0], atol=1e-12)
    # human at world (1, 2): along goal 2, lateral -1; velocity world +x -> lateral -0.5
    np.testing.assert_allclose(row[6:], [2.0, -1.0, 0.0, -0.5, 0.3, np.hypot(1, 2), 0.6], atol=1e-12)


def test_goal_at_45_degrees_hand_computed():
    s = np.sqrt(0.5)
    humans = np.array([[1.0, 0.0, 0.0, 1.0, 0.25]])
    st = CrowdState(robot(px=0.0, py=0.0, vx=1.0, vy=0.0, gx=3.0, gy=3.0), humans)
    row = joint_state(st)[0]
    assert row[0] == pytest.approx(np.hypot(3, 3))
    np.testing.assert_allclose(row[4:6], [s, -s], atol=1e-12)  # robot velocity
    np.testing.assert_allclose(row[6:8], [s, -s], atol=1e-12)  # human offset (1, 0)
    np.testing.assert_allclose(row[8:10], [s, s], atol=1e-12)  # human velocity (0, 1)
    assert row[10] == 0.25 and row[11] == pytest.approx(1.0) and row[12] == pytest.approx(0.55)


def test_translation_and_rotation_invariance():
    rng = np.random.default_rng(0)
    humans = np.column_stack([rng.normal(size=(5, 4)), np.full(5, 0.3)])
    base = joint_state(CrowdState(robot(px=0.1, py=-1.0, vx=0.2, vy=0.5, gx=1.0, gy=3.0), humans))
    # Rotate and shift the whole world: robot-centric features must not change.
    a = 0.7
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])

    def tf(p):
        return p @ R.T + np.array([5.0, -2.0])

    h2 = humans.copy()
    h2[:, :2], h2[:, 2:4] = tf(humans[:, :2]), humans[:, 2:4] @ R.T
    rp, gp, rv = tf(np.array([0.1, -1.0])), tf(np.array([1.0, 3.0])), np.array([0.2, 0.5]) @ R.T
    moved = joint_state(CrowdState(np.array([*rp, *rv, 0.3, *gp, 1.0, 0.0]), h2))
    np.testing.assert_allclose(moved, base, atol=1e-9)


def test_frame_stack_rule_at_t0_t1_t2():
    s = [np.full((2, 13), float(t)) for t in range(4)]
    fs = FrameStack()
    assert [f[0, 0] for f in fs.reset(s[0])] == [0, 0, 0]
    assert [f[0, 0] for f in fs.push(s[1])] == [0, 0, 1]
    assert [f[0, 0] for f in fs.push(s[2])] == [0, 1, 2]
    out = fs.push(s[3])
    assert [f[0, 0] for f in out] == [1, 2, 3]
    assert out.shape == (3, 2, 13) and out.dtype == np.float32
    assert [f[0, 0] for f in stack_frames(s[:2])] == [0, 0, 1]
