"""Entry points that refused garbage badly (issue #15): `rehab.sim` passes dicts to Rust through
serde and stops on Ctrl-C; free modes and closed-form charts with a delay name their field."""
import json
import pathlib
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

rehab = pytest.importorskip("rehab")
from rehab import InvalidInputError  # noqa: E402


def teaching(duration, **patient):
    return {
        "session": {"duration_s": duration, "dt_s": np.float64(0.001), "tau_s": 0.03, "delay_samples": np.int64(1)},
        "sensor": {"noise_n": 0.0, "bias_n": np.zeros(3)},
        "patient": {"kind": "constant", "force_n": np.float32(3.0), **patient},
        "controller": {"kind": "kovacs-stepan", "kp_s_per_kg": 0.01},
        "guard": {"enabled": np.bool_(False)},
    }


def test_numpy_values_reach_the_typed_scenario():
    s = rehab.sim.summary(teaching(np.float64(0.2)), overrides={"session.seed": np.int64(3)})
    assert s["kind"] == "kovacs-stepan" and s["simulated_s"] == pytest.approx(0.2, abs=1e-9)
    # the same scenario as TOML text gives the same figures
    s2 = rehab.sim.summary(teaching(0.2), overrides={"session.seed": 3})
    assert s2["peak_joint_speed_rad_per_s"] == pytest.approx(s["peak_joint_speed_rad_per_s"], rel=1e-12)


def test_bad_dict_values_name_their_field():
    with pytest.raises(InvalidInputError, match="patient.ramp_s"):
        rehab.sim.summary(teaching(0.2, ramp_s=1.0))  # the teaching-in law reads no ramp
    with pytest.raises(TypeError, match="session.duration_s"):
        rehab.sim.summary(teaching(object()))
    with pytest.raises(InvalidInputError, match="session.duration_s"):
        rehab.sim.summary(teaching(float("nan")))


def test_ctrl_c_stops_a_long_session_and_keeps_its_log(tmp_path):
    out = tmp_path / "long.mcap"
    code = textwrap.dedent(f"""
        import rehab, sys
        try:
            rehab.sim.run(overrides={{"session.duration_s": 1e6}}, out={str(out)!r})
        except KeyboardInterrupt:
            print("interrupted", flush=True)
            sys.exit(0)
        sys.exit(1)
    """)
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    time.sleep(3.0)
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    stdout, _ = p.communicate(timeout=30)
    assert p.returncode == 0 and "interrupted" in stdout
    assert time.monotonic() - t0 < 10.0
    log = rehab.io.read_mcap(str(out), frames=False)
    assert len(log["/joint_states"]["t_ns"]) > 100


def test_free_modes_beyond_the_loop_are_refused():
    s, m2 = 1200.0, 3.0
    a = np.array([[0.0, -1.0], [s / m2, 0.0]])
    b = np.array([[1.0], [0.0]])
    c = np.array([[s, 0.0], [0.0, 1.0]])
    r = rehab.analysis.sampled_loop(a, b, c, law="kovacs-stepan", kp=0.01, tau=0.03, delay=1, free_modes=1)
    assert r["stable"]
    with pytest.raises(InvalidInputError, match="free_modes"):
        rehab.analysis.sampled_loop(a, b, c, law="kovacs-stepan", kp=0.01, tau=0.03, delay=1, free_modes=5)


def test_closed_form_chart_with_a_delay_names_the_delay():
    with pytest.raises(InvalidInputError, match="delay") as e:
        rehab.analysis.chart(x=("gamma", 0.1, 2.0, 4), y=("p", -1.0, 1.0, 4), delay=2)
    assert "NaN" not in str(e.value) and "general" in str(e.value)


def test_session_overview_takes_what_read_mcap_returns(session_log):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    channels = rehab.io.read_mcap(str(session_log["path"]))
    for given in (channels, {"channels": channels}):
        fig = rehab.plot.session_overview(given)
        # the circle's panels: its mode never changes, so the safety state has no twin axis
        assert fig._suptitle is not None
        assert [a.get_title() for a in fig.axes] == [
            "flange path (base frame)", "forces", "radial error", "triggered assistance",
            "safety state"]
    with pytest.raises(InvalidInputError, match="read_mcap"):
        rehab.plot.session_overview({"summary": {}})


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: rehab.control.KovacsStepan(kp_s_per_kg=0.01, delay_samples=-1), "delay_samples"),
        (lambda: rehab.analysis.chart(x=("gamma", 0.1, 2.0, 4), y=("p", -1.0, 1.0, 4), delay=-2, method="general"), "delay"),
        (lambda: rehab.control.Moughamir(np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]]), max_error_m=0.05), "trajectory"),
    ],
)
def test_negative_counts_and_nan_paths_name_their_keyword(call, name):
    with pytest.raises(InvalidInputError, match=name):
        call()


# --- inverse kinematics: a rigid transform in, a verified solution or UnreachableError out


def test_ik_refuses_what_is_not_a_rigid_transform():
    arm = rehab.Robot.ur5()
    q = np.array([0.4, -1.2, 1.1, -0.9, 1.3, 0.5])
    pose = arm.forward_kinematics(q)
    scaled = pose.copy()
    scaled[:3, :3] *= 1.5
    mirrored = pose.copy()
    mirrored[:3, 0] *= -1.0
    nan = pose.copy()
    nan[0, 3] = np.nan
    for bad in (scaled, mirrored, nan):
        with pytest.raises(InvalidInputError, match="`pose`"):
            arm.inverse_kinematics(bad, q)


def test_ik_reaches_the_singular_pose_and_solves_other_tips_exactly():
    arm = rehab.Robot.ur5()
    q = np.array([0.0, 0.0, 0.0, -1.43, 0.0, 0.0])  # shoulder and wrist singular at once
    pose = arm.forward_kinematics(q)
    sol = arm.inverse_kinematics(pose, np.ones(6))
    assert np.abs(arm.forward_kinematics(sol) - pose).max() <= 1e-9
    urdf = pathlib.Path(__file__).resolve().parents[2] / "urdf" / "ur5.urdf"
    orthosis = rehab.Robot.from_urdf(str(urdf), tip="orthosis")
    q = np.array([0.3, -1.0, 1.0, -0.5, 1.0, 0.2])
    pose = orthosis.forward_kinematics(q)
    sol = orthosis.inverse_kinematics(pose, q + 0.05)
    assert np.abs(orthosis.forward_kinematics(sol) - pose).max() <= 1e-9
    far = pose.copy()
    far[0, 3] = 2.0
    with pytest.raises(rehab.UnreachableError):
        orthosis.inverse_kinematics(far, q)


# --- bounded work, signals, status


def test_teaching_in_simulation_is_bounded_before_it_allocates():
    ti = rehab.analysis.TeachingIn(m2=3.0, s2=1200.0, tau=0.03)
    with pytest.raises(InvalidInputError, match="duration_s.*2 000 000"):
        ti.simulate(0.01, 1.0, 1e12)
    with pytest.raises(InvalidInputError, match="substeps"):
        ti.simulate(0.01, 1.0, 1.0, substeps=-1)
    t, fe = ti.simulate(0.01, 1.0, 1.0)
    assert len(t) == len(fe) and np.isfinite(fe).all()


def _interrupted(code):
    p = subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], stdout=subprocess.PIPE,
                         text=True)
    assert p.stdout is not None
    assert p.stdout.readline().strip() == "started"
    time.sleep(0.5)
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    stdout, _ = p.communicate(timeout=60)
    return p.returncode, stdout, time.monotonic() - t0


def test_a_long_chart_stops_on_ctrl_c():
    # a general chart at d = 50: about a minute of work
    rc, stdout, dt = _interrupted("""
        import sys, rehab
        print("started", flush=True)
        try:
            rehab.analysis.chart(('kp', 0.001, 0.02, 300), ('s2', 500.0, 2000.0, 300),
                                 delay=50, method='general')
        except KeyboardInterrupt:
            print("interrupted", flush=True)
            sys.exit(0)
        sys.exit(1)
    """)
    assert rc == 0 and "interrupted" in stdout, stdout
    assert dt < 5.0


def test_a_long_batch_run_stops_on_ctrl_c():
    # a controller's run over a 10⁶-sample recording (broadcast: no memory on the Python
    # side), timed once; the second run is interrupted a fifth of the way in. A run that did
    # not check for signals would answer after the rest of the call (≈ 0.8·t_call); the
    # chunked loop answers within a chunk of 65 536 samples.
    code = textwrap.dedent("""
        import sys, time, numpy as np, rehab
        k = 1_000_000
        q = np.broadcast_to(np.array([0.0, -1.2, 1.6, -2.0, -1.57, 0.0]), (k, 6))
        pose = rehab.Robot.ur5().forward_kinematics(q[0])
        args = (q, np.broadcast_to(np.zeros(6), (k, 6)), np.broadcast_to(pose[:3, 3], (k, 3)),
                np.broadcast_to(pose[:3, :3], (k, 3, 3)), np.broadcast_to(np.zeros(6), (k, 6)),
                np.broadcast_to(np.zeros(6), (k, 6)))
        c = rehab.control.TaskId(omega_rad_per_s=[10.0] * 6)
        t0 = time.monotonic()
        c.run(*args)
        print(f"started {time.monotonic() - t0}", flush=True)
        try:
            c.run(*args)
        except KeyboardInterrupt:
            print("interrupted", flush=True)
            sys.exit(0)
        sys.exit(1)
    """)
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None
    line = p.stdout.readline().split()
    assert line[0] == "started", line
    t_call = float(line[1])
    time.sleep(0.2 * t_call)
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    stdout, _ = p.communicate(timeout=120)
    dt = time.monotonic() - t0
    assert p.returncode == 0 and "interrupted" in stdout, stdout
    assert dt < 0.5 * t_call, f"answered after {dt:.3f} s of a {t_call:.3f} s call"


def test_every_controller_reports_its_status():
    pid = rehab.control.Pid(kp=1.0, ki=0.5, dt_s=0.01)
    assert np.isfinite(pid.step(1.0)) and pid.status == "ok"
    held = pid.step(np.nan)
    assert np.isfinite(held) and pid.status == "non-finite-input"
    out = pid.run(np.array([1.0, np.nan, 1.0]))
    assert np.isfinite(out).all() and pid.status == "non-finite-input"
    pid.run(np.ones(3))
    assert pid.status == "ok"
    ks = rehab.control.KovacsStepan(kp_s_per_kg=0.01)
    ks.step(np.inf, 0.0)
    assert ks.status == "non-finite-input"
    lp = rehab.control.LowPass(tau_s=0.1, dt_s=0.01)
    lp.step(np.nan)
    assert lp.status == "non-finite-input"
    joint = rehab.control.JointId(omega_rad_per_s=np.full(6, 10.0))
    z = np.zeros(6)
    joint.step(z, z, z, z, z)
    assert joint.status == "ok"
    with pytest.raises(InvalidInputError, match="`q`"):  # a vector step refuses NaN outright
        joint.step(np.full(6, np.nan), z, z, z, z)
    rows = np.zeros((3, 6))
    rows[1, 2] = np.nan  # a batch holds the output over the bad row and flags it
    tau = joint.run(rows, rows * 0, rows * 0, rows * 0, rows * 0)
    assert np.isfinite(tau).all() and joint.status == "non-finite-input"


def test_config_errors_name_the_users_keyword():
    with pytest.raises(InvalidInputError, match="`mode_ramp_s`"):
        rehab.control.ThesisHybrid(dt_s=0.002, mode_ramp_s=-1.0)
    cfg = rehab.control.SlidingImpedance.default_config(0.002)
    assert cfg["dt_s"] == 0.002 and list(cfg["kd"]) == [30.0] * 6
    # the dict round-trips: the same controller as the default one, to the bit
    q, qd = np.full(6, 0.1), np.zeros(6)
    a = rehab.control.SlidingImpedance(**cfg).step(q, qd, np.zeros(6), np.zeros(6), np.zeros(6))
    b = rehab.control.SlidingImpedance(dt_s=0.002).step(q, qd, np.zeros(6), np.zeros(6),
                                                         np.zeros(6))
    np.testing.assert_array_equal(a, b)
    assert np.abs(a).max() > 0


def test_cli_chart_npy_is_what_numpy_loads_and_what_python_computes(sim_bin, tmp_path):
    """`rehab-sim chart --format npy` arrays load with numpy as written ([y, x]) and equal the
    Python chart to the bit; the CSV of the same chart reads back to the same values."""
    args = [str(sim_bin), "chart", "teaching-in", "--gamma", "0.05:2.5:120", "--p", "-2:3:90", "--out", str(tmp_path)]
    subprocess.run(args + ["--format", "npy"], check=True, capture_output=True)
    subprocess.run(args, check=True, capture_output=True)
    rho = np.load(tmp_path / "spectral_radius.npy")
    stable = np.load(tmp_path / "stable.npy")
    c = rehab.analysis.chart(x=("gamma", 0.05, 2.5, 120), y=("p", -2.0, 3.0, 90))
    assert rho.shape == (90, 120) and rho.dtype == np.float64 and stable.dtype == np.bool_
    np.testing.assert_array_equal(rho, c["spectral_radius"])
    np.testing.assert_array_equal(stable, c["stable"])
    np.testing.assert_array_equal(np.load(tmp_path / "x.npy"), c["x"])
    np.testing.assert_array_equal(np.load(tmp_path / "y.npy"), c["y"])
    csv = np.loadtxt(tmp_path / "chart.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(csv[:, 2], rho.ravel())
    np.testing.assert_array_equal(csv[:, 3].astype(bool), stable.ravel())


def test_the_model_plant_from_python_matches_rapier_and_refuses_a_compliant_sensor():
    """`session.plant = "model"` runs the same scenario on rehab-core's dynamics: the summary
    figures agree with Rapier's (the default world), by semi-implicit Euler and by RK4, and a
    compliant sensor (or RK4 on Rapier) is refused by name."""
    sc = teaching(3.0)
    a = rehab.sim.summary(sc)
    b = rehab.sim.summary(sc, overrides={"session.plant": "model"})
    # (this 3 N push is held at the hand-guiding speed by the limiter on both plants, not
    # stopped)
    for k in ["growth_per_sample", "peak_joint_speed_rad_per_s", "peak_tcp_speed_m_per_s", "time_limited_s",
              "force_error_peak_n"]:
        assert a[k] is not None and b[k] == pytest.approx(a[k], rel=0.02), k
    assert b["spectral_radius"] == a["spectral_radius"]
    with pytest.raises(InvalidInputError, match="orthosis.model"):
        rehab.sim.summary(sc, overrides={"session.plant": "model", "orthosis.model": "multibody"})
    # RK4 on the model plant: the same figures; on Rapier it is refused by name
    c = rehab.sim.summary(sc, overrides={"session.plant": "model", "session.integrator": "rk4"})
    assert c["time_limited_s"] == pytest.approx(a["time_limited_s"], rel=0.02)
    assert c["growth_per_sample"] == pytest.approx(b["growth_per_sample"], rel=0.005)
    with pytest.raises(InvalidInputError, match="session.integrator"):
        rehab.sim.summary(sc, overrides={"session.integrator": "rk4"})
