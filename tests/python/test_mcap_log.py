"""Session logs open in the Python `mcap` readers with the embedded schemas only
(issue: session logs as MCAP)."""
import json
import random
import signal
import subprocess
import time

import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

EXPECTED_RATE = {  # messages per second of simulated time
    "/joint_states": 1000.0,
    "/patient/wrench": 1000.0,
    "/ft_sensor/wrench": 500.0,
    "/controller/joint_command": 500.0,
    "/controller/state": 500.0,
    "/tf": 100.0,
    "/clock": 100.0,
    "/patient/markers": 100.0,
}
LATCHED = ["/robot_description", "/tf_static", "/reference/path", "/reference/path_markers"]


def decoded(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
        return [(ch.topic, msg_raw.log_time, msg) for _, ch, msg_raw, msg in reader.iter_decoded_messages()]


def test_every_channel_decodes_with_embedded_schemas(session_log):
    msgs = decoded(session_log["path"])
    topics = {t for t, _, _ in msgs}
    assert set(EXPECTED_RATE) | set(LATCHED) <= topics


def test_counts_match_duration_times_rate(session_log):
    msgs = decoded(session_log["path"])
    counts = {}
    for t, _, _ in msgs:
        counts[t] = counts.get(t, 0) + 1
    for topic, rate in EXPECTED_RATE.items():
        assert counts[topic] == round(session_log["duration_s"] * rate), (topic, counts[topic])
    for topic in LATCHED:
        assert counts[topic] == 1


def test_timestamps_are_monotonic_and_equal_header_stamps(session_log):
    last = {}
    for topic, log_time, msg in decoded(session_log["path"]):
        assert log_time >= last.get(topic, 0), topic
        last[topic] = log_time
        header = getattr(msg, "header", None)
        if header is not None and topic not in LATCHED:
            assert header.stamp.sec * 1_000_000_000 + header.stamp.nanosec == log_time


def test_first_joint_torques_are_gravity_compensation_in_newton_metres(session_log, sim_bin):
    first = next(m for t, _, m in decoded(session_log["path"]) if t == "/joint_states")
    assert list(first.name)[:2] == ["shoulder_pan_joint", "shoulder_lift_joint"]
    q = ",".join(repr(x) for x in first.position)
    out = subprocess.run([str(sim_bin), "robot", "gravity", "--q", q], check=True, capture_output=True, text=True)
    g = json.loads(out.stdout)["gravity_nm"]
    for applied, expected in zip(first.effort, g):
        assert abs(applied - expected) < 1e-9
    # the shoulder carries the arm and the 3.3 kg orthosis: tens of N·m, not thousands
    assert 10.0 < abs(first.effort[1]) < 150.0


def test_run_metadata_and_summary(session_log):
    with open(session_log["path"], "rb") as f:
        reader = make_reader(f)
        md = {m.name: m.metadata for m in reader.iter_metadata()}
    assert "rehab.run" in md and "rehab.summary" in md
    assert "[session]" in md["rehab.run"]["scenario"]
    assert md["rehab.run"]["seed"] == "1"
    summary = json.loads(md["rehab.summary"]["summary"])
    assert summary["simulated_s"] == pytest.approx(3.0)
    assert summary["safety_state"] == "normal"


def stream_count(data: bytes) -> int:
    """Messages a streaming reader gets out of a (possibly truncated) file."""
    import io

    n = 0
    try:
        for record in StreamReader(io.BytesIO(data), skip_magic=False).records:
            if type(record).__name__ == "Message":
                n += 1
    except Exception:  # the truncated tail
        pass
    return n


def test_truncated_logs_read_up_to_the_last_complete_chunk(session_log):
    data = session_log["path"].read_bytes()
    full = stream_count(data)
    assert full == 11_404  # 3 s: 3000 + 3000 + 3 × 1500 + 300 (/tf) + 300 (/clock) + 300 (/patient/markers) + 4 latched
    rng = random.Random(7)
    offsets = sorted(rng.randrange(len(data) // 2, len(data)) for _ in range(8))
    previous = 0
    for off in offsets:
        n = stream_count(data[:off])
        assert previous <= n <= full
        previous = n
    assert previous > 0


def test_sigkill_leaves_a_readable_file(sim_bin, tmp_path):
    out = tmp_path / "killed.mcap"
    p = subprocess.Popen([str(sim_bin), "run", "-q", "--set", "session.duration_s=600.0", "--set", "log.chunk_size=65536", "--out", str(out)])
    time.sleep(2.0)
    p.send_signal(signal.SIGKILL)
    p.wait()
    n = stream_count(out.read_bytes())
    assert n > 1000, n


def test_ctrl_c_finishes_the_file_cleanly(sim_bin, tmp_path):
    out = tmp_path / "interrupted.mcap"
    p = subprocess.Popen([str(sim_bin), "run", "-q", "--set", "session.duration_s=600.0", "--out", str(out)])
    time.sleep(2.0)
    p.send_signal(signal.SIGINT)
    # finished, and told apart from a session that ran to its end: 128 + SIGINT
    assert p.wait(timeout=60) == 130
    with open(out, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_summary() is not None
        md = {m.name: m.metadata for m in reader.iter_metadata()}
    assert json.loads(md["rehab.summary"]["summary"])["interrupted"] is True


def test_unwritable_path_and_full_disk_are_clear_errors(sim_bin, tmp_path):
    r = subprocess.run([str(sim_bin), "run", "-q", "--out", str(tmp_path / "no" / "such" / "dir.mcap")], capture_output=True, text=True)
    assert r.returncode != 0 and "cannot create log" in r.stderr
    r = subprocess.run([str(sim_bin), "run", "-q", "--out", "/dev/full"], capture_output=True, text=True)
    assert r.returncode != 0 and "No space left" in r.stderr


def test_read_mcap_gives_dataframes_when_pandas_is_there(session_log):
    """With pandas (installed by the test command), read_mcap gives DataFrames indexed by
    time [s], the controller state with named columns, the same numbers as the arrays."""
    import numpy as np
    import pandas as pd

    import rehab

    frames = rehab.io.read_mcap(session_log["path"])
    arrays = rehab.io.read_mcap(session_log["path"], frames=False)
    st = frames["/controller/state"]
    assert isinstance(st, pd.DataFrame)
    assert tuple(st.columns) == rehab.io.CONTROLLER_STATE_COLUMNS
    # typed where the message is: the mode and safety state by name, the trigger a bool
    assert st["mode"].dtype.name == "category" and set(st["mode"].cat.categories) == set(rehab.io.MODE_NAMES)
    assert st["safety_state"].iloc[0] == "normal" and st["triggered"].dtype == bool
    # the same numbers as the arrays, the categories as their codes
    back = rehab.io.to_arrays(frames)
    np.testing.assert_array_equal(back["/controller/state"]["data"], arrays["/controller/state"]["data"])
    np.testing.assert_allclose(st.index.to_numpy(), arrays["/controller/state"]["t_ns"] * 1e-9)
    # named columns: the joints by name, the wrench by axis
    assert "position.shoulder_pan_joint" in frames["/joint_states"].columns
    assert list(frames["/ft_sensor/wrench"].columns) == list(rehab.io.WRENCH_COLUMNS)
    assert arrays["/joint_states"]["columns"][6] == "velocity.shoulder_pan_joint"
    js = frames["/joint_states"]
    assert len(js) == round(session_log["duration_s"] / session_log["dt_s"])
    assert js.index[1] - js.index[0] == pytest.approx(session_log["dt_s"])
    # topics with times only come back as empty frames on their time index
    assert frames["/tf"].shape[1] == 0 and len(frames["/tf"]) == len(arrays["/tf"]["t_ns"])


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_every_compression_reads_back_in_the_python_readers(sim_bin, tmp_path, compression):
    """`log.compression` (issue #27): each kind of chunk decodes in the Python mcap reader,
    with the same messages as rehab's own reader counts."""
    out = tmp_path / f"{compression}.mcap"
    subprocess.run(
        [str(sim_bin), "run", "-q", "--set", "session.duration_s=0.5", "--set", f'log.compression="{compression}"', "--out", str(out)],
        check=True,
    )
    msgs = decoded(out)
    js = [m for t, _, m in msgs if t == "/joint_states"]
    assert len(js) == 500
    assert len(js[-1].position) == 6
    with open(out, "rb") as f:
        reader = make_reader(f)
        chunks = {c.compression for c in reader.get_summary().chunk_indexes}
    assert chunks == {"" if compression == "none" else compression}, chunks


def test_rehab_reads_a_killed_log_up_to_its_last_chunk(session_log, tmp_path):
    """A log cut at several sizes, as a SIGKILL leaves it, reads back in rehab.io.read_mcap up
    to its last complete chunk, with a warning that says where it ended (issue #27); a
    missing file is a FileNotFoundError."""
    import rehab

    data = session_log["path"].read_bytes()
    whole = rehab.io.read_mcap(session_log["path"], frames=False)
    n_whole = len(whole["/joint_states"]["t_ns"])
    seen = []
    for frac in (0.35, 0.6, 0.85):
        cut = tmp_path / f"cut{frac}.mcap"
        cut.write_bytes(data[: int(len(data) * frac)])
        with pytest.warns(rehab.io.TruncatedLogWarning, match="read up to its last complete chunk"):
            part = rehab.io.read_mcap(cut, frames=False)
        n = len(part["/joint_states"]["t_ns"])
        assert 0 < n < n_whole
        # what was read is the start of the whole log, exactly
        assert (part["/joint_states"]["data"] == whole["/joint_states"]["data"][:n]).all()
        seen.append(n)
    assert seen == sorted(seen)
    with pytest.raises(FileNotFoundError):
        rehab.io.read_mcap(tmp_path / "no-such.mcap")


def test_safety_events_come_back_decoded(sim_bin, tmp_path):
    """/safety/events as its messages say (issue #27): kind, reason, value, limit, states and
    an at-rest event's stopping time, in both of read_mcap's forms."""
    import rehab

    out = tmp_path / "stop.mcap"
    subprocess.run(
        [str(sim_bin), "run", "-q", "--set", "session.duration_s=1.5", "--set", "disturbance.offset_n=400.0",
         "--set", "disturbance.start_s=0.5", "--out", str(out)],
        check=True,
    )
    ev = rehab.io.read_mcap(out, frames=False)["/safety/events"]
    # a 400 N push saturates the 50 N sensor: the stop, then brakes, then at rest
    assert ev["kind"][0] == "sensor-saturated" and "at-rest" in ev["kind"], ev["kind"]
    assert ev["value"][0] > ev["limit"][0] == 50.0 and ev["from_state"][0] == "normal"
    assert ev["to_state"][0] == "protective-stop" and ev["index"][0] >= -1
    rest = ev["kind"].index("at-rest")
    assert 0 < ev["stopping_time_s"][rest] <= 0.5 and "at rest" in ev["reason"][rest]
    df = rehab.io.read_mcap(out)["/safety/events"]
    assert list(df["kind"].astype(str)) == ev["kind"]
    assert df.index[0] == pytest.approx(ev["t_ns"][0] * 1e-9)


# --- the viewer (issue #27): the arm's visuals, the patient's markers, the layout ---------

import math
import pathlib
import xml.etree.ElementTree as ET

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]


def quat_matrix(q):
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def frames_at(msgs, t_ns):
    """child -> (parent, R, p) from /tf_static and the /tf message at t_ns."""
    out = {}
    for topic, log_time, m in msgs:
        if topic == "/tf_static" or (topic == "/tf" and log_time == t_ns):
            for tr in m.transforms:
                v = tr.transform.translation
                out[tr.child_frame_id] = (tr.header.frame_id, quat_matrix(tr.transform.rotation), np.array([v.x, v.y, v.z]))
    return out


def in_base(frames, name):
    """The frame's position in base_link, composed from the transforms a viewer sees."""
    R, p = np.eye(3), np.zeros(3)
    while name != "base_link":
        parent, r, t = frames[name]
        R, p = r @ R, r @ p + t
        name = parent
    return p


def logged(sim_bin, tmp_path, scenario=None, seconds=1.0):
    out = tmp_path / "viewer.mcap"
    cmd = [str(sim_bin), "run", "-q"] + ([str(ROOT / "scenarios" / scenario)] if scenario else [])
    subprocess.run(cmd + ["--set", f"session.duration_s={seconds}", "--out", str(out)], check=True)
    return decoded(out)


@pytest.mark.parametrize("scenario", [None, "articulated_spastic_circle.toml", "teaching_in_stable.toml"])
def test_every_visual_of_the_urdf_has_its_frame_in_tf(sim_bin, tmp_path, scenario):
    msgs = logged(sim_bin, tmp_path, scenario, 0.2)
    urdf = next(m.data for t, _, m in msgs if t == "/robot_description")
    robot = ET.fromstring(urdf)
    with_visuals = {link.get("name") for link in robot.iter("link") if link.find("visual") is not None}
    # the robot, the sensor, the orthosis and its handle are drawn
    assert {"base_link", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link",
            "wrist_3_link", "ft_sensor", "orthosis"} <= with_visuals
    names = {v.get("name") for v in robot.iter("visual")}
    assert {"handle", "orthosis_shell"} <= names
    for g in robot.iter("geometry"):
        assert g.find("mesh") is None  # primitives only, no copied meshes
    children, parents = set(), set()
    for t, _, m in msgs:
        if t in ("/tf", "/tf_static"):
            for tr in m.transforms:
                children.add(tr.child_frame_id)
                parents.add(tr.header.frame_id)
    for link in with_visuals:
        assert link in children or (link == "base_link" and link in parents), link


def test_the_force_patients_hand_is_on_the_handle(sim_bin, tmp_path):
    msgs = logged(sim_bin, tmp_path, None, 1.0)
    hands = [(lt, m) for t, lt, m in msgs if t == "/patient/markers"]
    assert len(hands) == 100
    for lt, m in hands[::10]:
        (hand,) = m.markers
        assert hand.ns == "patient_hand" and hand.type == 2 and hand.header.frame_id == "base_link"
        p = hand.pose.position
        tcp = in_base(frames_at(msgs, lt), "orthosis")
        assert np.linalg.norm(np.array([p.x, p.y, p.z]) - tcp) < 1e-9
        assert hand.scale.x == pytest.approx(0.09)


def test_the_articulated_arm_is_drawn_from_its_joints(sim_bin, tmp_path):
    msgs = logged(sim_bin, tmp_path, "articulated_spastic_circle.toml", 1.0)
    arms = [(lt, m) for t, lt, m in msgs if t == "/patient/markers"]
    assert len(arms) == 100
    lengths = []
    for lt, m in arms:
        limb, joints = m.markers
        assert (limb.ns, limb.type, joints.ns, joints.type) == ("patient_arm", 4, "patient_joints", 7)
        pts = np.array([[p.x, p.y, p.z] for p in limb.points])
        assert pts.shape == (3, 3)
        lengths.append((np.linalg.norm(pts[1] - pts[0]), np.linalg.norm(pts[2] - pts[1])))
        # the wrist is tied to the handle by the cuff: within a few centimetres of the TCP
        assert np.linalg.norm(pts[2] - in_base(frames_at(msgs, lt), "orthosis")) < 0.03
        # the arm moves in the shoulder's sagittal plane (the joints turn about -y)
        assert np.ptp(pts[:, 1]) < 1e-12
    # rehab's own reader gives the same points, named
    import rehab.io
    df = rehab.io.read_mcap(tmp_path / "viewer.mcap")["/patient/markers"]
    assert list(df.columns) == [f"{j}.{c}" for j in ("shoulder", "elbow", "wrist") for c in "xyz"]
    last = np.array([[p.x, p.y, p.z] for p in arms[-1][1].markers[0].points]).ravel()
    assert np.array_equal(df.iloc[-1].to_numpy(), last)
    lengths = np.array(lengths)
    # rigid segments: Winter's 0.186 H and 0.146 H (H = 1.75 m by default)
    assert np.ptp(lengths, axis=0).max() < 1e-12
    assert lengths[0] == pytest.approx([0.186 * 1.75, 0.146 * 1.75], rel=1e-9)


def test_the_path_marker_is_the_reference_path(session_log):
    msgs = decoded(session_log["path"])
    path = next(m for t, _, m in msgs if t == "/reference/path")
    (strip,) = next(m for t, _, m in msgs if t == "/reference/path_markers").markers
    assert strip.type == 4 and strip.header.frame_id == "base_link"
    a = np.array([[p.x, p.y, p.z] for p in strip.points])
    b = np.array([[ps.pose.position.x, ps.pose.position.y, ps.pose.position.z] for ps in path.poses])
    assert a.shape == (101, 3) and np.array_equal(a, b)


def message_fields(msg, path):
    for part in path:
        msg = getattr(msg, part)
    return msg


def test_the_foxglove_layout_names_channels_and_fields_the_log_has(session_log):
    """docs/foxglove-layout.json: every topic and message path of its panels resolves in a
    default session's log, through the independent decoder."""
    layout = json.loads((ROOT / "docs" / "foxglove-layout.json").read_text())
    msgs = decoded(session_log["path"])
    first = {}
    for t, _, m in msgs:
        first.setdefault(t, m)
    with open(session_log["path"], "rb") as f:
        channels = {c.topic for c in make_reader(f).get_summary().channels.values()}
    cfg = layout["configById"]
    kinds = {k.split("!")[0] for k in cfg}
    assert {"3D", "Plot", "StateTransitions", "Table"} <= kinds
    paths = []
    for panel in cfg.values():
        paths += [p["value"] for p in panel.get("paths", [])]
        if "topicPath" in panel:
            paths.append(panel["topicPath"])
        for layer in panel.get("layers", {}).values():
            if layer.get("sourceType") == "topic":
                paths.append(layer["topic"])
        paths += list(panel.get("topics", {}))
    assert len(paths) >= 12
    for p in paths:
        topic = max((t for t in channels if p == t or p.startswith(t + ".")), key=len, default=None)
        assert topic is not None, p
        field = p[len(topic) + 1:]
        if field:  # a message path: its fields exist in the decoded message
            message_fields(first[topic], field.split("."))
    # the layout's panels are all placed in its mosaic
    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])
    assert sorted(leaves(layout["layout"])) == sorted(cfg)


def test_the_committed_urdf_is_the_generators_output(tmp_path):
    """urdf/*.urdf come from scripts/gen_urdf.py, visuals included: one place for each fact."""
    subprocess.run(["python3", str(ROOT / "scripts" / "gen_urdf.py"), "--out", str(tmp_path)], check=True)
    for name in ["ur5.urdf", "planar2.urdf"]:
        assert (tmp_path / name).read_text() == (ROOT / "urdf" / name).read_text(), name
