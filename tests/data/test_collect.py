import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from policy.crowd.config import SEED_CAPACITY, SEED_OFFSETS, CrowdConfig, case_seed
from policy.crowd.state import joint_state
from policy.crowd.world import CrowdWorld
from policy.data.collect import collect, episode_seeds, parts_dir
from policy.data.dataset import EVENT_CODES, load_dataset
from policy.data.stats import dataset_stats, episodes_of

N = 1500
KEYS = ("observations", "actions", "rewards", "next_observations", "terminals")


def same(a, b):
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in KEYS) and all(
        np.array_equal(a.infos[k], b.infos[k]) for k in a.infos
    )


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    path = tmp_path_factory.mktemp("ref") / "ref.h5"
    collect(CrowdConfig(), N, path, workers=1, seed=3, progress=False, episodes_per_part=7)
    return load_dataset(path)


def test_same_content_whatever_the_worker_count_and_batch(reference, tmp_path):
    collect(CrowdConfig(), N, tmp_path / "w2.h5", workers=2, seed=3, progress=False, episodes_per_part=11)
    assert same(load_dataset(tmp_path / "w2.h5"), reference)
    collect(CrowdConfig(), N, tmp_path / "b1.h5", workers=1, seed=3, progress=False, batch=1)
    assert same(load_dataset(tmp_path / "b1.h5"), reference)  # nor on how many episodes run in lock-step
    collect(CrowdConfig(), N, tmp_path / "s4.h5", workers=1, seed=4, progress=False)
    assert not np.array_equal(load_dataset(tmp_path / "s4.h5").actions, reference.actions)


def test_kill_9_then_resume_equals_uninterrupted(reference, tmp_path):
    out = tmp_path / "k.h5"
    code = (
        "from policy.crowd.config import CrowdConfig; from policy.data.collect import collect; "
        f"collect(CrowdConfig(), {N}, {str(out)!r}, workers=1, seed=3, progress=False, episodes_per_part=7)"
    )
    proc = subprocess.Popen([sys.executable, "-c", code])
    parts = parts_dir(out)
    deadline = time.time() + 60
    while len(list(parts.glob("part-*.npz"))) < 2 and time.time() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists() and parts.is_dir()
    with pytest.raises(ValueError, match="--resume"):
        collect(CrowdConfig(), N, out, seed=3, progress=False, episodes_per_part=7)
    with pytest.raises(ValueError, match="seed"):
        collect(CrowdConfig(), N, out, seed=9, resume=True, progress=False, episodes_per_part=7)
    collect(CrowdConfig(), N, out, seed=3, resume=True, progress=False, episodes_per_part=7)
    assert same(load_dataset(out), reference) and not parts.exists()


def test_existing_file_needs_force(tmp_path):
    out = tmp_path / "d.h5"
    collect(CrowdConfig(), 200, out, seed=0, progress=False)
    before = out.read_bytes()
    with pytest.raises(ValueError, match="--force"):
        collect(CrowdConfig(), 200, out, seed=1, progress=False)
    assert out.read_bytes() == before  # nothing already written is lost
    collect(CrowdConfig(), 200, out, seed=1, force=True, progress=False)
    assert out.read_bytes() != before


def test_schema_semantics(reference):
    d, ev = reference, reference.infos["event"]
    assert len(d) == N and d.observations.shape == (N, 3, 6, 13) and d.observations.dtype == np.float32
    terminal = np.isin(ev, [EVENT_CODES["success"], EVENT_CODES["collision"]])
    assert np.array_equal(d.terminals.astype(bool), terminal)
    assert not np.any(d.terminals[ev == EVENT_CODES["timeout"]])
    # transitions chain within an episode: s' of step t is s of step t+1
    same_ep = d.infos["episode_id"][1:] == d.infos["episode_id"][:-1]
    assert np.array_equal(d.next_observations[:-1][same_ep], d.observations[1:][same_ep])
    # eq. 14 padding at t = 0 and t = 1
    first = np.flatnonzero(d.infos["step"] == 0)
    o = d.observations[first]
    assert np.array_equal(o[:, 0], o[:, 2]) and np.array_equal(o[:, 1], o[:, 2])
    assert np.array_equal(d.next_observations[first][:, 0], o[:, 2])
    # the executed (clipped) action is stored and rewards follow eq. 5 at the ends
    assert np.all(np.hypot(*d.actions.T) <= 1.0 + 1e-6)
    assert np.all(d.rewards[ev == EVENT_CODES["collision"]] == np.float32(-0.25))
    # only the last episode may be cut by the capacity
    ends = np.r_[np.flatnonzero(~same_ep), len(d) - 1]
    assert np.all(ev[ends[:-1]] != EVENT_CODES["running"])


def test_timeouts_are_flagged_not_terminal(tmp_path):
    out = tmp_path / "t.h5"
    collect(CrowdConfig(time_limit=3.0), 300, out, seed=0, progress=False)
    d = load_dataset(out)
    timeouts = h5py.File(out)["timeouts"][()]
    assert timeouts.any() and not d.terminals[timeouts].any()
    assert np.all(d.infos["step"][timeouts] == 11)


def test_collection_never_plays_validation_or_test_cases(reference):
    # Every collected episode starts away from the start of every validation and test case.
    world = CrowdWorld(CrowdConfig())
    cases = np.stack(
        [
            joint_state(world.reset(case_seed(phase, i)))
            for phase in ("val", "test")
            for i in range(SEED_CAPACITY[phase])
        ]
    ).astype(np.float32)
    starts = reference.observations[reference.infos["step"] == 0][:, -1]
    gap = np.abs(starts[:, None] - cases[None]).max(axis=(2, 3)).min(axis=1)
    assert len(starts) > 10 and gap.min() > 0.1
    # ...and its world seed is a train seed, whatever the collection seed.
    assert min(episode_seeds(s, e)[0] for s in range(3) for e in range(200)) >= SEED_OFFSETS["train"]


def test_attributes_and_stats(reference):
    a = reference.attrs
    assert a["scenario"] == "simple" and a["noise_std"] == 0.1 and a["seed"] == 3 and "created" in a
    assert json.loads(a["env_config"])["human_num"] == 6 and a["package_version"]
    m = dataset_stats(reference)
    assert m["capacity"] == N and 0.5 < m["success_rate"] <= 1.0 and m["nav_time_s"] > 8


def test_stats_paths_include_the_last_step(reference):
    cfg, d = CrowdConfig(), reference
    eps, spans = episodes_of(d, cfg), d.complete_episodes()
    assert len(eps) == len(spans) and any(ep.event == "success" for ep in eps)
    for ep, (a, b) in zip(eps, spans):
        assert len(ep.robot_xy) == ep.steps + 1  # the start of every step, then the end
        assert ep.path_length() == pytest.approx(np.hypot(*d.actions[a:b].T).sum() * cfg.dt, rel=1e-4)
        if ep.event == "success":  # the path ends within a robot radius of the goal, not a step short
            goal = d.infos["robot_state"][a, 5:7]
            assert np.hypot(*(np.asarray(ep.robot_xy[-1]) - goal)) <= cfg.radius + 1e-5


def test_ctrl_c_stops_within_seconds_and_resume_equals_uninterrupted(tmp_path):
    """SIGINT to the whole process group (a terminal's Ctrl-C) with 2 workers."""
    n, out = 30_000, tmp_path / "c.h5"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "policy",
            "collect",
            "--transitions",
            str(n),
            "--out",
            str(out),
            "--workers",
            "2",
            "--seed",
            "3",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    parts = parts_dir(out)
    deadline = time.time() + 60
    while not list(parts.glob("part-*.npz")) and time.time() < deadline and proc.poll() is None:
        time.sleep(0.01)
    t0 = time.time()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert time.time() - t0 < 5
    assert proc.returncode == 130, err
    lines = [ln for ln in err.splitlines() if "collect simple" not in ln and ln.strip()]
    assert len(lines) == 1 and "--resume" in lines[0] and "Traceback" not in err, err
    assert not out.exists() and list(parts.glob("part-*.npz"))
    collect(CrowdConfig(), n, out, workers=2, seed=3, resume=True, progress=False)
    collect(CrowdConfig(), n, tmp_path / "ref.h5", workers=1, seed=3, progress=False)
    assert same(load_dataset(out), load_dataset(tmp_path / "ref.h5"))


def test_a_running_collection_holds_a_lock(tmp_path):
    out = tmp_path / "l.h5"
    holder = subprocess.Popen(["sleep", "30"])
    try:
        (tmp_path / "l.h5.lock").write_text(str(holder.pid))
        with pytest.raises(ValueError, match=f"another collection \\(pid {holder.pid}\\)"):
            collect(CrowdConfig(), 200, out, seed=3, resume=True, progress=False)
        assert sorted(p.name for p in tmp_path.iterdir()) == ["l.h5.lock"]  # refused before touching anything
    finally:
        holder.kill()
        holder.wait()
    collect(CrowdConfig(), 200, out, seed=3, progress=False)  # the lock of a dead process is taken over
    assert out.exists() and not (tmp_path / "l.h5.lock").exists()


def test_a_run_that_fails_its_checks_leaves_nothing(tmp_path):
    out = tmp_path / "f.h5"
    with pytest.raises(ValueError, match="--seed"):
        collect(CrowdConfig(), 200, out, seed=-1, progress=False)
    assert list(tmp_path.iterdir()) == []


def test_a_dead_worker_is_reported_not_waited_on(tmp_path, monkeypatch):
    import policy.data.collect as collect_module
    from policy.util.errors import UserError

    monkeypatch.setattr(collect_module, "collect_episodes", lambda *args: os._exit(3))  # as the OOM killer would
    t0 = time.time()
    with pytest.raises(UserError, match="worker died .exit code 3"):
        collect(CrowdConfig(), 5000, tmp_path / "d.h5", workers=2, seed=3, progress=False)
    assert time.time() - t0 < 10
    assert list(tmp_path.iterdir()) == []  # no part was complete: nothing to resume, nothing left


def _keep_zip_without_lengths(p):
    with np.load(p) as z:
        kept = {k: z[k] for k in z.files if k != "lengths"}
    with open(p, "wb") as f:
        np.savez(f, **kept)


@pytest.mark.parametrize(
    "damage",
    [
        lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]),  # truncated
        lambda p: p.write_bytes(b"not a zip file"),
        _keep_zip_without_lengths,
    ],
    ids=["truncated", "garbage", "missing-key"],
)
def test_a_damaged_part_is_one_line_on_resume(tmp_path, monkeypatch, damage):
    from policy.data import collect as collect_module

    out, real, written = tmp_path / "d.h5", collect_module._write_part, []

    def stop_after_two(*a, **kw):
        real(*a, **kw)
        written.append(1)
        if len(written) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(collect_module, "_write_part", stop_after_two)
    with pytest.raises(KeyboardInterrupt):
        collect(CrowdConfig(), 3000, out, seed=1, progress=False, episodes_per_part=2)
    monkeypatch.setattr(collect_module, "_write_part", real)
    part = sorted(parts_dir(out).glob("part-*.npz"))[0]
    damage(part)
    with pytest.raises(ValueError, match=f"{part.name}: damaged .*--force") as e:
        collect(CrowdConfig(), 3000, out, seed=1, resume=True, progress=False, episodes_per_part=2)
    assert "\n" not in str(e.value)


def test_a_sensor_adds_its_stacks_and_leaves_the_true_ones(reference, tmp_path):
    from policy.perception.centres import DetectorConfig
    from policy.perception.sensor import SensorConfig
    from policy.util.errors import DatasetError

    lds = SensorConfig("tracker", DetectorConfig(miss_prob=0.1, max_range=3.5))
    path = tmp_path / "lds.h5"
    attrs = collect(CrowdConfig(), N, path, workers=2, seed=3, progress=False, episodes_per_part=7, sensor=lds)
    assert same(load_dataset(path), reference)  # the behaviour acted on the truth: the same episodes
    assert SensorConfig.from_dict(json.loads(attrs["sensor"])) == lds
    seen = load_dataset(path, observations="perceived")
    assert SensorConfig.from_dict(seen.attrs["sensor"]) == lds
    assert np.array_equal(seen.actions, reference.actions) and np.array_equal(seen.rewards, reference.rewards)
    unseen = seen.observations[..., 10] == 0
    assert 0.1 < unseen.mean() < 0.9 and not np.any(reference.observations[..., 10] == 0)
    # the next stack of a row is the stack of the row after it within an episode, as for the truth
    go_on = reference.infos["episode_id"][1:] == reference.infos["episode_id"][:-1]
    assert np.array_equal(seen.next_observations[:-1][go_on], seen.observations[1:][go_on])
    both = load_dataset(path, observations="both")  # every transition twice: as seen, then as it was
    n = len(reference)
    assert len(both) == 2 * n and np.array_equal(both.observations[:n], seen.observations)
    assert np.array_equal(both.next_observations[n:], reference.next_observations)
    assert all(np.array_equal(both.infos[k], np.concatenate([reference.infos[k]] * 2)) for k in reference.infos)
    with pytest.raises(DatasetError, match="no perceived observations"):
        load_dataset(_plain(tmp_path), observations="perceived")


def _plain(tmp_path):
    path = tmp_path / "plain.h5"
    collect(CrowdConfig(), 200, path, progress=False)
    return path
