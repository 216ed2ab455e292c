"""`deploy --bag`: a ROS 2 bag read back by two independent readers (rosbags' rosbag2 reader and the mcap
package's), its topics, types, counts, stamps and frames; the LaserScan writer on a synthetic scan; the
same bag for one worker and two; one-line refusals and atomic writes. `replay`: a deploy's bag replays to
its own commands bit for bit, and a bag from elsewhere by its topic flags."""

import errno
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags", reason="deploy --bag needs pip install -e '.[ros]'")
pytest.importorskip("mcap", reason="the second reader: pip install -e '.[ros]'")

from mcap.reader import make_reader  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.interfaces import QosDurability  # noqa: E402

from policy.cli.main import main  # noqa: E402
from policy.util.errors import UserError  # noqa: E402
from turtlebot_sim.bag import (  # noqa: E402
    GAP_S,
    LATCHED,
    START_S,
    TOPICS,
    CaseLog,
    Messages,
    Topic,
    case_offsets,
    check_bag,
    topic_of,
    write_bag,
    write_raw,
)
from turtlebot_sim.bodies import WAFFLE_URDF  # noqa: E402

SHORT = ["--scenario", "simple", "--time-limit", "1.5", "--episodes", "2", "--perception", "tracker"]
VIDEO = ["--width", "32", "--height", "24", "--frames-per-step", "2"]


def read_rosbags(bag: Path):
    """[(topic, stamp ns, message)] in file order, and {topic: (type, count, durability)} (rosbag2 reader)."""
    with AnyReader([bag]) as reader:
        conns = {c.topic: (c.msgtype, c.msgcount, c.ext.offered_qos_profiles[0].durability) for c in reader.connections}
        messages = [(c.topic, t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()]
    return messages, conns


def read_mcap(bag: Path):
    """{topic: schema name}, per-topic counts, log times in file order and raw messages (the mcap package)."""
    files = list(bag.glob("*.mcap"))
    assert [f.name for f in files] == [f"{bag.name}.mcap"]
    with open(files[0], "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        types = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
        counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
        rows = [(ch.topic, m.log_time, bytes(m.data)) for _, ch, m in reader.iter_messages(log_time_order=False)]
    return types, counts, rows


@pytest.fixture(scope="module")
def deployed(tmp_path_factory):
    """Two short tracker cases, case 0 filmed, with one worker and with two."""
    root = tmp_path_factory.mktemp("bags")
    out = {}
    for workers in (1, 2):
        bag, js = root / f"w{workers}", root / f"w{workers}.json"
        argv = ["deploy", *SHORT, "--workers", str(workers), "--bag", str(bag), "--json", str(js)]
        assert main([*argv, "--video", str(root / f"w{workers}.mp4"), *VIDEO]) == 0
        out[workers] = bag, json.loads(js.read_text())
    return out


def test_both_readers_agree_on_topics_types_counts_and_order(deployed):
    bag, m = deployed[1]
    messages, conns = read_rosbags(bag)
    types, counts, rows = read_mcap(bag)
    steps = [round(c["time_s"] / m["config"]["dt"]) for c in m["cases"]]
    expect = {
        "/tf": sum(steps) + len(steps),  # the start and every step
        "/odom": sum(steps) + len(steps),
        "/humans/true": sum(steps) + len(steps),
        "/humans/tracked": sum(steps) + len(steps),  # perception tracker: what the policy was shown
        "/st2orl/humans": sum(steps) + len(steps),  # the policy's humans and robot row, exactly
        "/st2orl/robot": sum(steps) + len(steps),
        "/cmd_vel": sum(steps),  # one command per step
        "/st2orl/action": sum(steps),
        "/camera/image/compressed": 2 * steps[0],  # --frames-per-step 2, case 0 only (the video's case)
        "/goal_pose": 2,
        "/st2orl/case": 2,
        "/st2orl/event": 2,
        "/tf_static": 1,
        "/st2orl/config": 1,
    }
    assert counts == expect and {t: c[1] for t, c in conns.items()} == expect
    assert types == {t: TOPICS[t] for t in expect} == {t: c[0] for t, c in conns.items()}
    latched = {t for t, c in conns.items() if c[2] == QosDurability.TRANSIENT_LOCAL}
    assert latched == LATCHED
    times = [t for _, t, _ in rows]
    assert times == sorted(times) and times[0] == int(START_S * 1e9)  # monotone, no zero stamp
    assert [(t, s) for t, s, _ in messages] == [(t, s) for t, s, _ in rows]  # the same messages, same order


def test_stamps_and_frames_follow_rep_105(deployed):
    bag, m = deployed[1]
    messages, _ = read_rosbags(bag)
    by = {}
    for topic, t, msg in messages:
        by.setdefault(topic, []).append((t, msg))
    ((_, static),) = by["/tf_static"]
    edges = {(x.header.frame_id, x.child_frame_id): x.transform.translation for x in static.transforms}
    assert edges[("map", "odom")].x == edges[("map", "odom")].y == 0
    assert edges[("base_footprint", "base_link")].z == pytest.approx(0.010)  # the URDF's fixed joints
    scan = edges[("base_link", "base_scan")]
    assert (scan.x, scan.y, scan.z) == pytest.approx((-0.064, 0.0, 0.122))
    for t, tf in by["/tf"]:
        (x,) = tf.transforms
        assert (x.header.frame_id, x.child_frame_id) == ("odom", "base_footprint")
        assert x.header.stamp.sec * 10**9 + x.header.stamp.nanosec == t  # header stamp = bag time
    for (t, odom), (_, tf) in zip(by["/odom"], by["/tf"]):
        assert odom.header.stamp.sec * 10**9 + odom.header.stamp.nanosec == t
        assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_footprint")
        assert odom.pose.pose.position.x == tf.transforms[0].transform.translation.x
        assert abs(odom.twist.twist.linear.x) <= 0.26 + 1e-6  # the Waffle's top speed, real units
    for _, cmd in by["/cmd_vel"]:
        assert abs(cmd.linear.x) <= 0.26 + 1e-9 and abs(cmd.angular.z) <= 1.82 + 1e-9  # the adapter's limits
    for topic in ("/humans/true", "/humans/tracked"):
        for _, arr in by[topic]:
            assert all(mk.header.frame_id == "odom" for mk in arr.markers)
    assert all(
        img.header.frame_id == "camera_topdown" and img.format == "jpeg" for _, img in by["/camera/image/compressed"]
    )
    # each case in its own time range, in case order, its metrics row at its start
    period = m["deploy"]["control_period_s"]
    starts = [t for t, _ in by["/st2orl/case"]]
    rows = [json.loads(s.data) for _, s in by["/st2orl/case"]]
    assert [r["case"] for r in rows] == [0, 1] and [r["event"] for r in rows] == [c["event"] for c in m["cases"]]
    steps = [round(c["time_s"] / m["config"]["dt"]) for c in m["cases"]]
    ends = [t for t, _ in by["/st2orl/event"]]
    assert ends[0] == starts[0] + round(steps[0] * period * 1e9) < starts[1]
    case0 = [t for t, _ in by["/tf"] if t <= ends[0]]
    assert case0 == [starts[0] + round(n * period * 1e9) for n in range(steps[0] + 1)]
    config = json.loads(by["/st2orl/config"][0][1].data)
    assert config["config"]["deploy"]["perception"] == "tracker" and config["episodes"] == 2


def test_the_bag_is_the_same_for_one_worker_and_two(deployed):
    one, two = (read_mcap(deployed[w][0])[2] for w in (1, 2))
    assert one == two  # every message, byte for byte, at the same time


def _log(steps=3, humans=2, beams=360, laser=None) -> CaseLog:
    """A synthetic case: the robot driving along x, humans standing, a scan with returns and none."""
    log = CaseLog(
        case=0,
        seed=7,
        control_period=0.5,
        k=0.2,
        goal=(0.0, 4.0),
        radii=[0.3] * humans,
        pedestrian_height=1.7,
        camera="topdown",
        event="success",
        laser=laser,
    )
    rng = np.random.default_rng(0)
    for n in range(steps + 1):
        log.pose.append((0.1 * n, -4.0, math.pi / 2))
        log.robot.append(np.array([0.1 * n, -4.0, 0.0, 1.0, 0.3, 0.0, 4.0, 1.0, math.pi / 2]))
        log.truth.append(np.column_stack([np.arange(humans), np.ones(humans), np.zeros((humans, 2))]))
        log.perceived.append(np.column_stack([log.truth[-1], np.full(humans, 0.3)]))
        log.seen.append(None)
        log.detected.append(None)
        ranges = rng.uniform(0.2, 3.0, beams).astype(np.float32)
        ranges[::7] = np.inf  # no return (REP 117)
        log.scans.append(ranges if laser else None)
        if n < steps:
            log.action.append((0.0, 1.0))
            log.cmd.append((0.2, 0.1))
    return log


@pytest.mark.parametrize("range_max", [3.5, None])
def test_laser_scan_writer_on_a_synthetic_scan(tmp_path, range_max):
    laser = {"range_min": 0.12, "range_max": range_max, "rate_hz": 5.0}
    log = _log(beams=360, laser=laser)
    bag = tmp_path / "scan"
    counts = write_bag(bag, [log], {"policy": "synthetic"}, [{"case": 0}], WAFFLE_URDF)
    assert counts["/scan"] == 4 and counts["/cmd_vel"] == 3
    messages, conns = read_rosbags(bag)
    assert conns["/scan"][0] == "sensor_msgs/msg/LaserScan"
    scans = [(t, s) for topic, t, s in messages if topic == "/scan"]
    for (t, scan), ranges in zip(scans, log.scans):
        assert scan.header.frame_id == "base_scan" and scan.header.stamp.sec * 10**9 + scan.header.stamp.nanosec == t
        assert scan.angle_min == 0.0 and scan.angle_increment == pytest.approx(2 * math.pi / 360)
        assert scan.angle_max == pytest.approx(359 * 2 * math.pi / 360)
        assert scan.range_min == pytest.approx(0.12)
        assert scan.range_max == (pytest.approx(3.5) if range_max else math.inf)
        assert scan.scan_time == pytest.approx(0.2) and scan.time_increment == pytest.approx(0.2 / 360)
        np.testing.assert_array_equal(scan.ranges, ranges)  # float32 exactly, inf kept
    assert [t for t, _ in scans] == [int(START_S * 1e9) + round(n * 0.5e9) for n in range(4)]
    types, counts_mcap, _ = read_mcap(bag)
    assert types["/scan"] == "sensor_msgs/msg/LaserScan" and counts_mcap["/scan"] == 4


def test_case_offsets_leave_each_case_its_own_range():
    a, b = _log(steps=3), _log(steps=10)  # 1.5 s and 5 s
    offsets = case_offsets([a, b, a])
    assert offsets[0] == START_S
    assert offsets[1] >= START_S + a.duration + GAP_S and offsets[1] == int(offsets[1])
    assert offsets[2] >= offsets[1] + b.duration + GAP_S


def test_bad_bag_paths_are_one_line(tmp_path, capsys, monkeypatch):
    base = ["deploy", "--scenario", "simple", "--time-limit", "1", "--episodes", "1"]
    (tmp_path / "afile").write_text("x")
    (tmp_path / "notabag").mkdir()
    (tmp_path / "notabag" / "keep.txt").write_text("mine")
    for bag, needle in [
        ("/no/such/folder/b", "does not exist"),
        (str(tmp_path / "afile"), "not a rosbag2 bag"),
        (str(tmp_path / "notabag"), "not a rosbag2 bag"),
        (str(tmp_path / "b.mcap"), "a bag is a folder"),
    ]:
        assert main([*base, "--bag", bag]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and needle in err and "--bag" in err, err
    assert (tmp_path / "notabag" / "keep.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "notabag"]
    monkeypatch.setitem(sys.modules, "rosbags", None)  # not installed
    with pytest.raises(UserError, match=r"pip install 'st2orl\[ros\]'"):
        check_bag(tmp_path / "b")


def test_a_bag_is_replaced_whole_or_not_at_all(tmp_path):
    bag = tmp_path / "b"
    write_bag(bag, [_log()], {"run": 1}, [{"case": 0}], WAFFLE_URDF)
    first = read_mcap(bag)[2]
    write_bag(bag, [_log(steps=5)], {"run": 2}, [{"case": 0}], WAFFLE_URDF)  # an earlier bag is replaced
    second = read_mcap(bag)[2]
    assert second != first and sorted(p.name for p in tmp_path.iterdir()) == ["b"]
    broken = _log()
    broken.cmd[1] = ("fast", 0.0)  # fails while the messages are built: nothing may change
    with pytest.raises((TypeError, ValueError)):
        write_bag(bag, [broken], {"run": 3}, [{"case": 0}], WAFFLE_URDF)
    assert read_mcap(bag)[2] == second and sorted(p.name for p in tmp_path.iterdir()) == ["b"]
    topic = topic_of(Messages(), "/cmd_vel")
    with pytest.raises(KeyError):  # a message of a topic it has no connection for: fails mid-write
        write_raw(bag, [topic], [("/cmd_vel", 5, b"\x00\x01\x00\x00" + bytes(48)), ("/nope", 6, b"")], {})
    assert read_mcap(bag)[2] == second and sorted(p.name for p in tmp_path.iterdir()) == ["b"]  # no temp folder
    with pytest.raises(UserError, match="could not be written"):
        write_bag(Path("/sys/b"), [_log()], {}, [{"case": 0}], WAFFLE_URDF)


def test_a_previous_bag_that_cannot_be_moved_back_is_kept_and_named(tmp_path, monkeypatch):
    """Both renames fail (the new bag in, the previous one back): the previous bag stays on disk, in the
    folder the one line names, not removed with the temp folder."""
    import turtlebot_sim.bag as bag_module

    bag = tmp_path / "b"
    write_bag(bag, [_log()], {"run": 1}, [{"case": 0}], WAFFLE_URDF)
    first = (bag / "b.mcap").read_bytes()
    real, aside = os.replace, []

    def replace(src, dst):
        if aside:  # the previous bag went aside: neither the new one nor it moves after
            raise OSError(errno.EIO, "Input/output error")
        aside.extend([True] if Path(src) == bag else [])
        real(src, dst)

    monkeypatch.setattr(bag_module.os, "replace", replace)
    with pytest.raises(UserError, match="nor the previous bag moved back; it is in") as e:
        write_bag(bag, [_log(steps=5)], {"run": 2}, [{"case": 0}], WAFFLE_URDF)
    monkeypatch.undo()
    kept = Path(str(e.value).rsplit("it is in ", 1)[1])
    assert not bag.exists() and (kept / "b.mcap").read_bytes() == first


def test_messages_carry_the_typestore_of_the_bags_distro():
    msgs = Messages()
    odom = msgs.odometry(5, 1.0, 2.0, math.pi / 2, 0.1, 0.2)
    raw = msgs.serialize(odom, "/odom")
    back = msgs.store.deserialize_cdr(raw, "nav_msgs/msg/Odometry")
    q = back.pose.pose.orientation
    assert (q.z, q.w) == pytest.approx((math.sin(math.pi / 4), math.cos(math.pi / 4)))
    assert back.twist.twist.angular.z == 0.2 and back.header.stamp.nanosec == 5


# --- st2orl replay --------------------------------------------------------------------------------


def test_replay_reproduces_the_recorded_commands_bit_for_bit(deployed, tmp_path):
    bag, m = deployed[1]
    out, js = tmp_path / "r", tmp_path / "r.json"
    assert main(["replay", str(bag), "--policy", "orca", "--out", str(out), "--json", str(js)]) == 0
    s = json.loads(js.read_text())
    assert s["max_abs_dv_mps"] == 0.0 and s["max_abs_domega_radps"] == 0.0
    for c, row in zip(s["cases"], m["cases"]):
        steps = round(row["time_s"] / m["config"]["dt"])
        assert c["case"] == row["case"] and c["steps"] == c["compared"] == c["actions_identical"] == steps
    # OUT: the bag's messages, and the policy's commands, byte for byte the recorded ones (the mcap reader)
    types, counts, rows = read_mcap(out)
    source = read_mcap(bag)[2]
    assert sorted(r for r in rows if r[0] not in ("/cmd_vel_replay", "/st2orl/replay")) == sorted(source)
    assert [r[1:] for r in rows if r[0] == "/cmd_vel_replay"] == [r[1:] for r in source if r[0] == "/cmd_vel"]
    assert types["/cmd_vel_replay"] == "geometry_msgs/msg/Twist"
    messages, conns = read_rosbags(out)  # and rosbags' reader
    assert conns["/st2orl/replay"][2] == QosDurability.TRANSIENT_LOCAL
    (note,) = [msg for topic, _, msg in messages if topic == "/st2orl/replay"]
    assert json.loads(note.data) == s
    # another policy (ORCA with more room) commands otherwise, and the summary says by how much
    assert main(["replay", str(bag), "--policy", "orca", "--safety-space", "0.6", "--json", str(js)]) == 0
    assert json.loads(js.read_text())["max_abs_dv_mps"] > 1e-3


def _renamed(bag: Path, out: Path, rename: dict, drop: set) -> Path:
    """A bag as one from elsewhere: some topics renamed, some dropped, every other byte as it was."""
    with AnyReader([bag]) as reader:
        keep = [c for c in reader.connections if c.topic not in drop]
        topics = [
            Topic(
                rename.get(c.topic, c.topic), c.msgtype, c.msgdef.data, c.digest, qos=tuple(c.ext.offered_qos_profiles)
            )
            for c in keep
        ]
        msgs = [(rename.get(c.topic, c.topic), t, bytes(raw)) for c, t, raw in reader.messages() if c in keep]
    write_raw(out, topics, msgs, {})
    return out


def test_replay_of_a_bag_from_elsewhere_takes_its_topics_by_flags(deployed, tmp_path, capsys):
    bag, m = deployed[1]
    foreign = _renamed(
        bag, tmp_path / "f", {"/odom": "/robot/odom", "/st2orl/humans": "/tracks"}, {"/st2orl/config", "/st2orl/robot"}
    )
    js = tmp_path / "f.json"
    base = ["replay", str(foreign), "--policy", "orca", "--json", str(js)]
    assert main(base) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "/odom (--odom)" in err and "/st2orl/humans (--people)" in err, err
    flags = [
        "--odom",
        "/robot/odom",
        "--people",
        "/tracks",
        "--scenario",
        "simple",
        "--speed-scale",
        str(m["deploy"]["k"]),
    ]
    assert main([*base, *flags]) == 0
    s = json.loads(js.read_text())
    assert all(c["actions_identical"] == c["actions_compared"] == c["steps"] for c in s["cases"])
    assert s["max_abs_domega_radps"] < 1e-12  # the heading now from /odom's quaternion: rounded, no more
    for argv, needle in [
        ([*base, *flags, "--people", "/humans/true"], "is visualization_msgs/msg/MarkerArray"),
        ([*base, *flags, "--topic", "/cmd_vel"], "has that topic already"),
        ([*base, *flags, "--topic", "noslash"], "--topic: a ROS topic name"),
        (["replay", str(tmp_path), "--policy", "orca"], "not a rosbag2 bag"),
        (["replay", str(bag), "--policy", "orca", "--out", str(bag)], "is the bag being replayed"),
    ]:
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and needle in err, err


def test_a_laser_deploy_records_its_scans(tmp_path):
    """perception laser: the world's own scans on /scan (the LDS-01's layout), its detector's people."""
    bag, js = tmp_path / "laser", tmp_path / "laser.json"
    argv = ["deploy", "--scenario", "simple", "--time-limit", "1", "--episodes", "1", "--perception", "laser"]
    assert main([*argv, "--bag", str(bag), "--json", str(js)]) == 0
    m = json.loads(js.read_text())
    steps = round(m["cases"][0]["time_s"] / m["config"]["dt"])
    laser = m["config"]["deploy"]["laser"]
    messages, conns = read_rosbags(bag)
    assert conns["/scan"][:2] == ("sensor_msgs/msg/LaserScan", steps + 1)
    assert conns["/humans/detected"][1] == steps + 1
    for topic, t, scan in messages:
        if topic == "/scan":
            assert scan.header.stamp.sec * 10**9 + scan.header.stamp.nanosec == t
            assert scan.header.frame_id == "base_scan" and len(scan.ranges) == laser["beams"]
            assert scan.angle_increment == pytest.approx(2 * math.pi / laser["beams"])
            assert scan.range_min == pytest.approx(laser["range_min"]) and scan.range_max == pytest.approx(3.5)
            finite = np.asarray(scan.ranges)[np.isfinite(scan.ranges)]
            assert ((finite >= laser["range_min"] - 1e-6) & (finite <= 3.5 + 1e-6)).all()
    assert read_mcap(bag)[1]["/scan"] == steps + 1


def test_sim2sim_writes_a_bag_per_pybullet_row(tmp_path):
    """sim2sim --bag PREFIX: one bag for each PyBullet row, named after it, holding that row's cases."""
    prefix, js = tmp_path / "s2s", tmp_path / "s2s.json"
    argv = ["sim2sim", "--policy", "st2orl", "--scenario", "simple", "--time-limit", "1", "--episodes", "1"]
    assert main([*argv, "--perception", "laser", "--bag", str(prefix), "--json", str(js)]) == 0
    res = json.loads(js.read_text())["results"]
    bags = sorted(p.name for p in tmp_path.iterdir() if p.is_dir())
    assert bags == ["s2s_pybullet_laser", "s2s_pybullet_truth"]
    for name, label in (("s2s_pybullet_truth", "PyBullet + truth"), ("s2s_pybullet_laser", "PyBullet + laser")):
        steps = round(res[label]["cases"][0]["time_s"] / 0.25)
        conns = read_mcap(tmp_path / name)[1]
        assert conns["/odom"] == steps + 1 and conns["/cmd_vel"] == steps
        assert ("/scan" in conns) == (label == "PyBullet + laser")
