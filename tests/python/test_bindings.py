"""The Python package `rehab` (issue: rehab for Python): the case study through Python, the
robot against its Rust twin (the CLI), a short session read back, and the error paths."""
import json
import pathlib
import subprocess

import numpy as np
import pytest

rehab = pytest.importorskip("rehab")
from rehab import InvalidInputError, RehabError  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
URDF = str(ROOT / "urdf" / "ur5.urdf")


def test_case_study_numbers_through_python():
    t = rehab.analysis.TeachingIn(m2=3.0, s2=1200.0, tau=0.03)
    assert t.omega_n == pytest.approx(20.0, abs=1e-12)
    assert t.gamma == pytest.approx(0.6, abs=1e-12)
    assert t.critical_gain == pytest.approx(0.024, abs=5e-4)
    assert t.stiffness_limit == pytest.approx(8200, abs=50)
    assert t.force_error_ratio(0.01) == pytest.approx(0.6, abs=1e-12)
    assert t.ns_omega == pytest.approx(1.239, abs=5e-4)
    assert t.ns_frequency_hz == pytest.approx(6.575, abs=5e-3)
    mu = t.multipliers(0.01)
    assert mu.dtype == np.complex128 and mu.shape == (3,)
    assert t.is_stable(0.01) and not t.is_stable(0.03)
    time, fe = t.simulate(0.01, 5.0, 6.0)
    assert fe[time > 4.0].mean() == pytest.approx(-3.0, rel=0.015)


def test_chart_arrays():
    c = rehab.analysis.chart(("gamma", 0.05, 2.5, 50), ("p", -2.0, 3.0, 40))
    assert c["spectral_radius"].shape == (40, 50) and c["stable"].dtype == bool
    assert 0 < c["stable"].mean() < 1


def test_robot_against_its_rust_twin(sim_bin):
    r = rehab.Robot.from_urdf(URDF, tip="orthosis")
    q = np.array([1.0, -1.5, 1.5, 0.0, 1.5, 0.0])
    out = subprocess.run([str(sim_bin), "robot", "gravity", "--q", ",".join(str(float(x)) for x in q)], capture_output=True, text=True, check=True)
    np.testing.assert_allclose(r.gravity(q), json.loads(out.stdout)["gravity_nm"], atol=1e-12)
    m = r.mass_matrix(q)
    assert np.allclose(m, m.T) and np.all(np.linalg.eigvalsh(m) > 0)
    qd = np.array([0.1, -0.2, 0.3, 0.1, 0.2, -0.1])
    tau = np.array([1.0, 20.0, 5.0, 0.5, 0.2, 0.1])
    qdd = r.forward_dynamics(q, qd, tau)
    np.testing.assert_allclose(r.rnea(q, qd, qdd), tau, atol=1e-9)
    np.testing.assert_allclose(r.coriolis(q, qd) @ qd + r.gravity(q), r.rnea(q, qd, np.zeros(6)), atol=1e-9)
    arm = rehab.Robot.from_urdf(URDF, tip="tool0")
    pose = arm.forward_kinematics(q)
    np.testing.assert_allclose(arm.inverse_kinematics(pose, q), q, atol=1e-7)
    j = arm.jacobian(q)
    assert j.shape == (6, 6)
    batch = r.gravity_batch(np.tile(q, (1000, 1)))
    np.testing.assert_allclose(batch[-1], r.gravity(q), atol=1e-12)


def test_short_session_with_its_mcap(tmp_path):
    out = tmp_path / "s.mcap"
    res = rehab.sim.run(None, overrides={"session.duration_s": 1.0}, out=out, frames=False)
    assert res["summary"]["simulated_s"] == pytest.approx(1.0)
    assert out.exists()
    js = res["channels"]["/joint_states"]
    assert js["data"].shape == (1000, 18)
    assert np.all(np.diff(js["t_ns"].astype(np.int64)) > 0)
    again = rehab.io.read_mcap(out, frames=False)
    np.testing.assert_array_equal(again["/joint_states"]["data"], js["data"])
    # one return type: sim.run's channels are read_mcap's, with the same `frames`
    pd = pytest.importorskip("pandas")
    res_frames = rehab.sim.run(None, overrides={"session.duration_s": 1.0}, out=tmp_path / "f.mcap")
    frames = rehab.io.read_mcap(tmp_path / "f.mcap")
    assert isinstance(res_frames["channels"]["/joint_states"], pd.DataFrame)
    assert res_frames["channels"].keys() == frames.keys()
    pd.testing.assert_frame_equal(res_frames["channels"]["/joint_states"], frames["/joint_states"])


@pytest.mark.parametrize(
    "call",
    [
        lambda: rehab.analysis.TeachingIn(m2=-3.0, s2=1200.0, tau=0.03),
        lambda: rehab.analysis.TeachingIn(m2=3.0, s2=1200.0, tau=float("nan")),
        lambda: rehab.analysis.TeachingIn(m2=3.0, s2=1200.0, tau=0.03).p(float("inf")),
        lambda: rehab.analysis.chart(("gamma", 2.0, 1.0, 10), ("p", -1, 1, 10)),
        lambda: rehab.analysis.chart(("sideways", 0.0, 1.0, 10), ("p", -1, 1, 10)),
        lambda: rehab.Robot.from_urdf(URDF).gravity(np.zeros(5)),
        lambda: rehab.Robot.from_urdf(URDF).gravity(np.array([0, 0, np.nan, 0, 0, 0.0])),
        lambda: rehab.Robot.from_urdf(URDF).gravity_batch(np.zeros((3, 4))),
        lambda: rehab.sim.run(None, overrides={"session.tau_s": 0.0015}),
        lambda: rehab.sim.run("[session]\nduration_s = 'x'\n"),
    ],
)
def test_error_paths_are_rehab_errors_and_value_errors(call):
    with pytest.raises(RehabError) as e:
        call()
    assert isinstance(e.value, ValueError)
    assert isinstance(e.value, InvalidInputError)
    assert str(e.value)


def test_a_missing_urdf_is_file_not_found():
    with pytest.raises(FileNotFoundError, match="/no/such.urdf"):
        rehab.Robot.from_urdf("/no/such.urdf")


# --- right by default (issue #28): the whole tree, as Pinocchio's model carries it ----------

Q_ISSUE = np.array([0.3, -1.2, 1.4, -1.6, -1.5, 0.2])


def _pinocchio_model(text):
    import pinocchio as pin  # a test dependency (scripts/test-all.sh): never skipped
    model = pin.buildModelFromXML(text)
    return pin, model, model.createData()


def _strip_beyond_flange(text):
    """The URDF without the links beyond tool0: the bare arm, for Pinocchio."""
    import xml.etree.ElementTree as ET
    robot = ET.fromstring(text)
    for el in list(robot):
        if (el.tag == "link" and el.get("name") in ("ft_sensor", "orthosis")) or (
                el.tag == "joint" and el.get("name") in ("ft_sensor_mount", "safety_relaxer")):
            robot.remove(el)
    return ET.tostring(robot, encoding="unicode")


@pytest.mark.parametrize("tip", ["tool0", "ft_sensor", "orthosis", "wrist_3_link"])
def test_a_urdf_model_is_the_whole_tree_as_pinocchio_has_it(tip):
    """Robot.from_urdf carries everything rigidly attached beyond its tip, for every tip:
    gravity, the mass matrix, inverse dynamics and the tip's pose equal Pinocchio's on the
    whole URDF."""
    text = pathlib.Path(URDF).read_text()
    pin, model, data = _pinocchio_model(text)
    r = rehab.Robot.from_urdf(URDF, tip=tip)
    beyond = {"tool0": ["ft_sensor", "orthosis"], "ft_sensor": ["orthosis"], "orthosis": [],
              "wrist_3_link": ["tool0", "ft_sensor", "orthosis"]}[tip]
    assert sorted(r.payload_links) == sorted(beyond)
    rng = np.random.default_rng(7)
    for q in [Q_ISSUE] + [rng.uniform(-np.pi, np.pi, 6) for _ in range(5)]:
        qd, qdd = rng.uniform(-1, 1, 6), rng.uniform(-2, 2, 6)
        np.testing.assert_allclose(r.gravity(q), pin.computeGeneralizedGravity(model, data, q), rtol=0, atol=1e-11)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(r.mass_matrix(q), M, rtol=0, atol=1e-11)
        np.testing.assert_allclose(r.rnea(q, qd, qdd), pin.rnea(model, data, q, qd, qdd), rtol=0, atol=1e-10)
        pin.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(r.forward_kinematics(q), data.oMf[model.getFrameId(tip)].homogeneous, atol=1e-12)
    # the issue's figures: Pinocchio on the whole URDF, -49.6 / -30.9 / -3.27 N·m on joints 2-4
    np.testing.assert_allclose(r.gravity(Q_ISSUE)[1:4], [-49.649, -30.919, -3.2726], atol=5e-3)


def test_the_defaults_carry_the_tooling_and_the_bare_arm_is_asked_for():
    text = pathlib.Path(URDF).read_text()
    pin, bare_model, bare_data = _pinocchio_model(_strip_beyond_flange(text))
    whole = rehab.Robot.ur5()
    np.testing.assert_array_equal(whole.gravity(Q_ISSUE), rehab.Robot.from_urdf(URDF).gravity(Q_ISSUE))
    assert whole.payload_links == ["ft_sensor", "orthosis"]
    assert whole.mass_kg - rehab.Robot.ur5(bare=True).mass_kg == pytest.approx(3.3, abs=1e-12)
    for bare in [rehab.Robot.ur5(bare=True), rehab.Robot.from_urdf(URDF, bare=True)]:
        assert bare.payload_links == []
        np.testing.assert_allclose(bare.gravity(Q_ISSUE), pin.computeGeneralizedGravity(bare_model, bare_data, Q_ISSUE),
                                   atol=1e-9)
    # the controllers given no robot use the same model: joint inverse dynamics holding a
    # pose at rest commands the whole tree's gravity torques
    z = np.zeros(6)
    held = rehab.control.JointId(omega_rad_per_s=np.full(6, 10.0)).step(Q_ISSUE, z, Q_ISSUE, z, z)
    np.testing.assert_allclose(held, whole.gravity(Q_ISSUE), atol=1e-12)
    assert "payload ft_sensor, orthosis" in repr(whole)
    assert "bare=True" in repr(rehab.Robot.ur5(bare=True))


def test_dtype_is_converted_or_refused():
    r = rehab.Robot.from_urdf(URDF)
    q = np.array([1, -1, 1, 0, 1, 0])
    # integers and lists are converted (cheap); strings are refused with the field's name
    np.testing.assert_array_equal(r.gravity(q), r.gravity(q.astype(float)))
    np.testing.assert_array_equal(r.gravity(list(q)), r.gravity(q.astype(float)))
    # a non-contiguous view gives the same numbers as its copy
    wide = np.zeros((6, 2))
    wide[:, 0] = q
    np.testing.assert_array_equal(r.gravity(wide[:, 0]), r.gravity(q.astype(float)))
    with pytest.raises(InvalidInputError, match="`q`"):
        r.gravity(np.array(["a"] * 6))
    with pytest.raises(InvalidInputError, match=r"shape \(6,\)"):
        r.gravity(np.zeros((2, 3)))


def test_controllers_from_python_equal_the_rust_steps():
    pid = rehab.control.Pid(kp=2.0, ki=4.0, kd=0.2, tf_s=0.05, dt_s=0.01)
    # hand-computed first step: U = K_p (e + dT/T_i e + 0), T_i = 0.5 s
    assert pid.step(1.0) == pytest.approx(2.0 * (1.0 + 0.01 / 0.5), abs=1e-12)
    e = np.sin(np.linspace(0, 10, 1000))
    a = rehab.control.Pid(kp=2.0, ki=4.0, kd=0.2, tf_s=0.05, dt_s=0.01)
    b = rehab.control.Pid(kp=2.0, ki=4.0, kd=0.2, tf_s=0.05, dt_s=0.01)
    np.testing.assert_array_equal(a.run(e), np.array([b.step(x) for x in e]))
    ks = rehab.control.KovacsStepan(kp_s_per_kg=0.01)
    assert ks.step(5.0, 0.1) == 0.0 and ks.step(0.0, 0.0) == pytest.approx(-0.05 + 0.1)
    # patient 4 below the trigger gets nothing; patient 2 is resisted to 5 N
    law = rehab.control.ForceLaw(law="pid", dt_s=0.002)
    u, trig = law.run(np.full(2000, 0.3))
    assert not trig.any() and np.all(u == 0)
    law = rehab.control.ForceLaw(law="pid", dt_s=0.002)
    u, trig = law.run(np.full(3000, 9.0))
    assert trig.all() and (9.0 + u[-1]) == pytest.approx(5.0, abs=0.05)
    with pytest.raises(InvalidInputError):
        rehab.control.Pid(kp=1.0, tf_s=0.0, dt_s=0.01)
    with pytest.raises(InvalidInputError):
        rehab.control.ForceLaw(law="magic", dt_s=0.002)


def test_general_sampled_loop_and_robust_certificate():
    # the teaching-in plant through the general method equals the closed form
    s, m2 = 1200.0, 3.0
    a = np.array([[0.0, -1.0], [s / m2, 0.0]])
    b = np.array([[1.0], [0.0]])
    c = np.array([[s, 0.0], [0.0, 1.0]])
    r = rehab.analysis.sampled_loop(a, b, c, law="kovacs-stepan", kp=0.01, tau=0.03, delay=1, free_modes=1)
    t = rehab.analysis.TeachingIn(m2=m2, s2=s, tau=0.03)
    assert r["spectral_radius"] == pytest.approx(t.spectral_radius(0.01), abs=1e-9)
    assert r["stable"] and r["map"].shape == (3, 3)
    cert = rehab.analysis.certify(m2=3.0, kp=0.01, tau=0.03, s2_range=(800.0, 1600.0))
    assert cert["certified"] and cert["decay_rate"] < 1.0 and cert["lyapunov"].shape == (2, 2)
    assert not rehab.analysis.certify(m2=3.0, kp=0.02, tau=0.03, s2_range=(1000.0, 1800.0))["certified"]
    with pytest.raises(InvalidInputError):
        rehab.analysis.sampled_loop(a, np.zeros((3, 1)), c, tau=0.03)


def test_moughamir_from_python():
    traj = np.stack([np.linspace(0, 1, 100), np.zeros(100), np.zeros(100)], axis=1)
    m = rehab.control.Moughamir(traj, max_error_m=0.1)
    x = np.array([0.5, 0.0, 0.0])
    o = m.step(x, np.zeros(3), np.array([0.0, 0.0, 9.81]))
    nearest = int(np.argmin(np.linalg.norm(traj - x, axis=1)))
    assert o["index"] == nearest
    assert o["alpha_index"] == pytest.approx(1.0 - np.linalg.norm(traj[nearest] - x) / 0.1, abs=1e-12)
    # on the path, the force cancelling gravity gives no acceleration (the ideal weight machine)
    o = m.step(traj[nearest], np.zeros(3), np.array([0.0, 0.0, 9.81]))
    np.testing.assert_allclose(o["accel"], 0.0, atol=1e-12)
    with pytest.raises(InvalidInputError):
        rehab.control.Moughamir(traj, max_error_m=0.0)


def test_other_session_kinds_from_python():
    """The singularity pass and Moughamir's flexion run from Python like any scenario."""
    sp = rehab.sim.summary(ROOT / "scenarios" / "singularity_pass_wrist.toml")
    assert sp["region_switches"] >= 4 and sp["peak_joint_speed_rad_per_s"] < np.pi
    fx = rehab.sim.run(ROOT / "scenarios" / "moughamir_flexion_10cm.toml", overrides={"session.duration_s": 1.0}, frames=False)
    assert fx["summary"]["mean_position_error_m"] > 0 and 0 < fx["summary"]["alpha_index"] <= 1
    st = fx["channels"]["/controller/state"]
    assert st["data"].shape[1] == len(rehab.io.CONTROLLER_STATE_COLUMNS)


def test_guarded_spastic_arm_from_python():
    """The guard's record comes back in the summary; its margin is in /controller/state."""
    g = rehab.sim.run(ROOT / "scenarios" / "articulated_spastic_guarded.toml", overrides={"session.duration_s": 4.0}, frames=False)
    s = g["summary"]
    assert s["guard"]["stiffness_n_per_m"] == pytest.approx(1800.0, rel=0.01)
    assert s["guard"]["kp_s_per_kg"] == pytest.approx(0.7 * s["guard"]["kp_crit_s_per_kg"], rel=1e-9)
    assert s["safety_events"] == 0 and s["reflex_peak_nm"] < 2.0
    cols = rehab.io.CONTROLLER_STATE_COLUMNS
    margin = g["channels"]["/controller/state"]["data"][:, cols.index("stability_margin")]
    assert np.all(np.isfinite(margin)) and margin[-1] == pytest.approx(0.3, abs=1e-6)
    assert "/patient/arm" in g["channels"]


def test_certify_cli_matches_python(sim_bin):
    """`rehab-sim certify --json` (issue #16) gives Python's certificate for the same request."""
    out = subprocess.run([str(sim_bin), "certify", "--json"], capture_output=True, text=True, check=True)
    cli = json.loads(out.stdout)
    py = rehab.analysis.certify(m2=3.0, kp=0.015, tau=0.03, s2_range=(800.0, 1600.0))
    assert cli["certified"] and py["certified"]
    assert cli["maps"] == py["maps"]
    assert cli["decay_rate"] == pytest.approx(py["decay_rate"], abs=1e-12)
    assert cli["worst_frozen_radius"] == pytest.approx(py["worst_frozen_radius"], abs=1e-12)
    assert cli["max_certified_gain_s_per_kg"] == pytest.approx(0.0150, abs=0.5e-4)


def test_gravity_on_the_circle_judged_from_the_log(tmp_path):
    """Blokkum eq. (5.9) on the UR5 (issue #29), judged from the log alone: the true force on
    the handle (`/patient/wrench`, the patient's force and the 5.7 kg arm's weight) plus the
    robot's force along the path (`/controller/state.control_force`) stays at the 5 N
    reference with the gravity-aware reference, within 0.5 N rms once triggered after 2 s;
    without it, the arm's weight along the path is what is left over."""
    def along_path(overrides):
        res = rehab.sim.run(str(ROOT / "scenarios" / "gravity_circle_pid.toml"),
                            overrides=overrides, out=tmp_path / "g.mcap")
        ch = res["channels"]
        cs, pw = ch["/controller/state"], ch["/patient/wrench"]
        pw = pw.reindex(cs.index, method="nearest")
        th = cs["phase"].to_numpy()
        tangent = np.stack([-np.sin(th), np.zeros_like(th), np.cos(th)], axis=1)
        f = pw[["force.x", "force.y", "force.z"]].to_numpy()
        total = (f * tangent).sum(axis=1) + cs["control_force"].to_numpy()
        keep = (cs.index.to_numpy() > 2.0) & cs["triggered"].to_numpy().astype(bool)
        return res["summary"], total[keep] - 5.0
    summary, err = along_path({})
    assert summary["turns"] > 1.5 and summary["safety_state"] == "normal"
    rms = float(np.sqrt(np.mean(err ** 2)))
    assert rms < 0.5, rms
    # the summary's figure (the sensed force and the modelled arm) is below the log's truth,
    # which holds the sensor's noise and the handle's own dynamics besides: both in the band
    assert summary["path_force_error_rms_n"] <= rms < 0.5, (rms, summary["path_force_error_rms_n"])
    summary, err = along_path({"controller.gravity_reference": False,
                               "controller.law": {"kind": "model-based", "omega_rad_per_s": 20.0}})
    assert summary["turns"] < 0.0
    assert float(np.sqrt(np.mean(err ** 2))) > 2.0
