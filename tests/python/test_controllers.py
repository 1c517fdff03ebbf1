"""Every controller of rehab-core from Python: configured from kwargs or a dict, stepped and
run in batch, checked against the robot model (its Rust twin) and closed forms, and every
error path typed."""
import numpy as np
import pytest

import rehab
from rehab import InvalidInputError
from rehab.control import from_dict

UR5 = rehab.Robot.ur5()
Q = np.array([0.3, -1.2, 1.4, -0.6, 1.2, 0.2])
RNG = np.random.default_rng(7)


def test_robot_batch_forms_equal_single_calls():
    q = RNG.uniform(-3, 3, (50, 6))
    qd = RNG.uniform(-1, 1, (50, 6))
    qdd = RNG.uniform(-2, 2, (50, 6))
    fk, jac = UR5.forward_kinematics_batch(q), UR5.jacobian_batch(q)
    tau, m = UR5.rnea_batch(q, qd, qdd), UR5.mass_matrix_batch(q)
    c, a = UR5.coriolis_batch(q, qd), UR5.forward_dynamics_batch(q, qd, tau)
    for k in (0, 17, 49):
        np.testing.assert_array_equal(fk[k], UR5.forward_kinematics(q[k]))
        np.testing.assert_array_equal(jac[k], UR5.jacobian(q[k]))
        np.testing.assert_array_equal(tau[k], UR5.rnea(q[k], qd[k], qdd[k]))
        np.testing.assert_array_equal(m[k], UR5.mass_matrix(q[k]))
        np.testing.assert_array_equal(c[k], UR5.coriolis(q[k], qd[k]))
    np.testing.assert_allclose(a, qdd, atol=1e-8)  # FD(RNEA(qdd)) = qdd over the batch
    with pytest.raises(InvalidInputError, match="`qd` has 3 rows"):
        UR5.rnea_batch(q, qd[:3], qdd)
    bad = q.copy()
    bad[4, 2] = np.nan
    with pytest.raises(InvalidInputError, match="row 4"):
        UR5.mass_matrix_batch(bad)


def test_joint_inverse_dynamics_at_rest_is_gravity():
    c = rehab.control.JointId(omega_rad_per_s=[20.0] * 6, robot=UR5)
    z = np.zeros(6)
    np.testing.assert_allclose(c.step(Q, z, Q, z, z), UR5.gravity(Q), atol=1e-9)
    # a position error e gives M(q)·ω²e + g(q) (Blokkum eq. 4.35 with κ0 = ω²)
    e = np.array([0.01, -0.02, 0.0, 0.01, 0.0, 0.0])
    np.testing.assert_allclose(c.step(Q, z, Q + e, z, z), UR5.mass_matrix(Q) @ (400.0 * e) + UR5.gravity(Q), atol=1e-9)
    k = 200
    qs = np.tile(Q, (k, 1)) + RNG.normal(0, 0.01, (k, 6))
    zs = np.zeros((k, 6))
    batch = rehab.control.JointId(omega_rad_per_s=[20.0] * 6).run(qs, zs, np.tile(Q, (k, 1)), zs, zs)
    single = rehab.control.JointId(omega_rad_per_s=[20.0] * 6)
    np.testing.assert_array_equal(batch, np.array([single.step(qs[i], z, Q, z, z) for i in range(k)]))


def test_task_inverse_dynamics_holding_its_pose_is_gravity():
    pose = UR5.forward_kinematics(Q)
    c = rehab.control.TaskId(omega_rad_per_s=[15.0] * 6)
    z6 = np.zeros(6)
    np.testing.assert_allclose(c.step(Q, z6, pose[:3, 3], pose[:3, :3], z6, z6), UR5.gravity(Q), atol=1e-8)
    k = 5
    out = rehab.control.TaskId(omega_rad_per_s=[15.0] * 6).run(
        np.tile(Q, (k, 1)), np.zeros((k, 6)), np.tile(pose[:3, 3], (k, 1)), np.tile(pose[:3, :3], (k, 1, 1)), np.zeros((k, 6)), np.zeros((k, 6))
    )
    np.testing.assert_allclose(out, np.tile(UR5.gravity(Q), (k, 1)), atol=1e-8)


def test_hybrid_controllers_map_the_force_error_through_the_jacobian():
    pose = UR5.forward_kinematics(Q)
    z6 = np.zeros(6)
    wd = np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0])
    # Raibert–Craig with z force-controlled (the thesis's S, 1 = force), kf = 0: τ = g + Jᵀ(S F_d)
    # at rest on its pose
    rc = rehab.control.RaibertCraig(omega_rad_per_s=[10.0] * 6, kf=0.0, force_select=[0, 0, 1, 0, 0, 0])
    tau = rc.step(Q, z6, pose[:3, 3], pose[:3, :3], z6, z6, wd, z6)
    np.testing.assert_allclose(tau, UR5.gravity(Q) + UR5.jacobian(Q).T @ wd, atol=1e-8)
    ws = rehab.control.WedelSaridis(omega_rad_per_s=[10.0] * 6, kf=0.0)
    assert np.all(np.isfinite(ws.step(Q, z6, Q, z6, z6, wd, z6)))
    # the former position selection is refused, not reinterpreted
    with pytest.raises(rehab.RehabError, match="force_select"):
        rehab.control.RaibertCraig(omega_rad_per_s=[10.0] * 6, kf=0.0, select=[1, 1, 0, 1, 1, 1])


def test_thesis_hybrid_from_kwargs_dict_and_batch():
    cfg = rehab.control.ThesisHybrid.default_config(0.002)
    assert cfg["trigger"]["threshold_n"] == 0.5 and cfg["force_law"]["kind"] == "pid"
    a = rehab.control.ThesisHybrid(dt_s=0.002, trigger={"threshold_n": 1.0}, mode="resistive")
    assert a.config["trigger"]["threshold_n"] == 1.0 and a.config["mode"] == "resistive"
    b = from_dict(rehab.control.ThesisHybrid, {"dt_s": 0.002, "trigger": {"threshold_n": 1.0}, "mode": "resistive"})
    k = 300
    q = np.tile(Q, (k, 1))
    f = np.tile([0.0, 0.0, 3.0], (k, 1))
    batch = a.run(q, np.zeros((k, 6)), f)
    single = [b.step(Q, np.zeros(6), [0.0, 0.0, 3.0]) for _ in range(k)]
    np.testing.assert_array_equal(batch["tau_nm"], np.array([s["tau_nm"] for s in single]))
    np.testing.assert_array_equal(batch["triggered"], [s["triggered"] for s in single])
    # the whole config round-trips through its dict
    c = rehab.control.ThesisHybrid(**{**a.config, "robot": UR5})
    assert c.config["mode"] == "resistive"
    lp = rehab.control.ThesisHybrid(dt_s=0.002, force_law={"kind": "lowpass", "gain": 2.0, "tau_s": 0.5})
    assert lp.config["force_law"] == {"kind": "lowpass", "gain": 2.0, "tau_s": 0.5}


def test_impedance_and_admittance_closed_forms():
    m, d, k = np.array([2.0] * 3), np.array([30.0] * 3), np.array([400.0] * 3)
    imp = rehab.control.Impedance(mass_kg=m, damping_n_s_per_m=d, stiffness_n_per_m=k)
    z = np.zeros(3)
    f = imp.step([0.01, 0, 0], z, z, z, z, z)
    assert np.all(np.isfinite(f)) and f[0] != 0.0
    # admittance: a constant force settles the reference at x0 + F/K
    adm = rehab.control.Admittance(mass_kg=m, damping_n_s_per_m=d, stiffness_n_per_m=k, dt_s=0.001, x0_m=[0.1, 0.2, 0.3])
    x, v = adm.run(np.tile([4.0, -8.0, 0.0], (5000, 1)))
    np.testing.assert_allclose(x[-1], [0.1 + 0.01, 0.2 - 0.02, 0.3], atol=1e-6)
    assert abs(v[-1]).max() < 1e-5


def test_stability_guard_estimates_the_stiffness_and_schedules_under_kp_crit():
    g = rehab.control.StabilityGuard(m2_kg=3.0, tau_s=0.03, kp_nominal_s_per_kg=0.02, margin=0.7, s_initial_n_per_m=500.0)
    x = 0.002 * np.sin(np.linspace(0, 40, 3000))
    out = g.run(list(4000.0 * x + 1.0), list(x))
    s_hat = out["stiffness_n_per_m"][-1]
    assert s_hat == pytest.approx(4000.0, rel=1e-3)
    crit = rehab.analysis.TeachingIn(m2=3.0, s2=4000.0, tau=0.03).critical_gain
    assert out["kp_crit_s_per_kg"][-1] == pytest.approx(crit, rel=1e-3)
    assert out["kp_s_per_kg"][-1] == pytest.approx(min(0.02, 0.7 * crit), rel=1e-3)
    with pytest.raises(InvalidInputError, match="margin"):
        rehab.control.StabilityGuard(m2_kg=3.0, tau_s=0.03, kp_nominal_s_per_kg=0.02, margin=1.5)


def test_trigger_and_supervisor():
    t = rehab.control.Trigger(dt_s=0.002, mean_window=25)
    active, ref, thr = t.run([0.2] * 100 + [3.0] * 100)
    # below the 0.5 N trigger nothing happens (patient 4); above it (after the 25-sample
    # moving mean has filled) the robot engages
    assert not active[:100].any() and active[-1] and ref[-1] == 5.0 and thr[-1] == 0.5
    # (the TCP limit opened: from rest, 10 N·m on every joint would carry the TCP past the
    # default 0.25 m/s within the step, which the supervisor predicts and stops)
    s = rehab.control.Supervisor(dt_s=0.002, torque_limit_nm=[10.0] * 6, torque_action="clip", sensor_range_n=1000.0, tcp_speed_limit_m_per_s=1000.0)
    z = np.zeros(6)
    o = s.step(0.0, Q, z, np.full(6, 50.0), z, 1)
    assert o["clipped"] and np.all(np.abs(o["tau_nm"]) <= 10.0 + 1e-12) and o["state"] == "normal"
    o = s.step(0.002, Q, z, z, np.array([400.0, 0, 0, 0, 0, 0]), 2)
    # the contact stop; and with joints of 10 N·m the hold cannot carry the arm's own weight,
    # so the brakes take it at once
    assert o["state"] == "braked" and o["brake"]
    kinds = [e["kind"] for e in s.events]
    assert "contact-force" in kinds and "stopping-limit" in kinds
    with pytest.raises(InvalidInputError, match="torque_action"):
        rehab.control.Supervisor(dt_s=0.002, torque_action="ignore")


def test_singularity_robust_switches_regions_near_the_elbow_singularity():
    sr = rehab.control.SingularityRobust(dt_s=0.002, omega_task=[10.0] * 6, omega_joint=[10.0] * 6)
    z6 = np.zeros(6)
    pose = UR5.forward_kinematics(Q)
    o = sr.step(Q, z6, pose[:3, 3], pose[:3, :3], z6, z6)
    assert o["region"] == 0 and np.all(np.isfinite(o["command"]))
    stretched = np.array([0.3, -1.2, 0.0, -0.6, 1.2, 0.2])  # s3 = 0: elbow singular
    o = sr.step(stretched, z6, pose[:3, 3], pose[:3, :3], z6, z6)
    assert o["region"] == 2 and np.all(np.isfinite(o["command"]))
    rate = rehab.control.SingularityRobustRate(dt_s=0.002, k_task=5.0, k_joint=5.0, alpha=0.1)
    assert rate.step(Q, pose[:3, 3], pose[:3, :3], z6)["region"] == 0
    assert rehab.control.SingularityRobust.default_regions()["alpha"] > 0


def test_sliding_impedance_and_6d_kovacs_stepan():
    sl = rehab.control.SlidingImpedance(dt_s=0.002, k=[20.0] * 6)
    tau = sl.step(Q, np.zeros(6), Q, np.zeros(6), np.zeros(6))
    assert np.all(np.isfinite(tau))
    with pytest.raises(InvalidInputError, match="kd"):
        rehab.control.SlidingImpedance(dt_s=0.002, kd=[1.0] * 6, kp=[100.0] * 6)
    # the 6-D law on a rotated sensor equals the 1-D law on each base axis
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    k6 = rehab.control.KovacsStepan6(gains=[0.01] * 6, delay_samples=1)
    k6.step([5.0, 0, 0, 0, 0, 0], rz, np.zeros(6))
    v = k6.step(np.zeros(6), rz, np.zeros(6))
    one = rehab.control.KovacsStepan(kp_s_per_kg=0.01)
    one.step(5.0, 0.0)
    np.testing.assert_allclose(v[:3], rz @ [one.step(0.0, 0.0), 0, 0], atol=1e-15)


def test_sliding_impedance_gains_come_from_the_bounds_of_eq_22():
    """Sharifi et al. eq. (22) (issue #29): the preset's switching gains meet the robot's
    bounds; a gain below its bound is refused by name unless accepted explicitly."""
    cfg = rehab.control.SlidingImpedance.default_config(0.001)
    b = cfg["bounds"]
    assert b["k_g"] > 49.6 and b["k_m"] > 1.0  # the UR5 with its tooling
    for i in range(6):
        assert cfg["k1"][i] >= b["joint_k_m"][i] and cfg["k2"][i] >= b["joint_k_c"][i]
        assert cfg["k3"][i] >= b["joint_k_g"][i] + cfg["k_d_nm"][i]
    low = list(cfg["k3"])
    low[3] = 0.5 * low[3]
    with pytest.raises(InvalidInputError, match=r"`k3`\[3\].*below its bound k_G,i \+ k_d,i"):
        rehab.control.SlidingImpedance(dt_s=0.001, k3=low)
    sl = rehab.control.SlidingImpedance(dt_s=0.001, k3=low, accept_gains_below_bounds=True)
    # bumpless: preloaded with the torque that held the arm, the first step returns it
    g = np.array([0.0, -49.6, -30.9, -3.27, 0.1, 0.0])
    sl.preload(g)
    tau = sl.step(Q, np.zeros(6), Q, np.zeros(6), np.zeros(6))
    np.testing.assert_allclose(tau, g, atol=1e-9)
    z, phi = sl.sliding()
    assert np.allclose(z, 0.0) and all(p > 0 for p in phi)
    # another robot's bounds: a bare arm's are smaller than the tooled one's
    bare = rehab.control.SlidingImpedance.default_config(0.001, robot=rehab.Robot.ur5(bare=True))
    assert bare["bounds"]["k_g"] < b["k_g"]


def test_both_hybrid_laws_of_the_thesis():
    """Blokkum's two hybrid laws (issue #29): the Jacobian-transpose scheme of §5.5 (the
    default) and the model-based law of eqs. (4.45)-(4.48), chosen by `law`."""
    jt = rehab.control.ThesisHybrid(dt_s=0.002)
    assert rehab.control.ThesisHybrid.default_config(0.002)["law"] == {"kind": "jacobian-transpose"}
    mb = rehab.control.ThesisHybrid(dt_s=0.002, law={"kind": "model-based", "omega_rad_per_s": 20.0})
    q = np.array([1.2, -1.6, 1.6, 0.0, 1.57, 0.0])
    a = jt.step(q, np.zeros(6), [0.5, 0.0, 2.0])["tau_nm"]
    b = mb.step(q, np.zeros(6), [0.5, 0.0, 2.0])["tau_nm"]
    assert np.all(np.isfinite(a)) and np.all(np.isfinite(b))
    assert np.max(np.abs(a - b)) > 1e-3
    with pytest.raises(InvalidInputError, match="law.omega_rad_per_s"):
        rehab.control.ThesisHybrid(dt_s=0.002, law={"kind": "model-based", "omega_rad_per_s": -1.0})
    with pytest.raises(InvalidInputError, match="law"):
        rehab.control.ThesisHybrid(dt_s=0.002, law={"kind": "computed-torque"})


def test_lowpass_is_blokkum_eq_5_8():
    lp = rehab.control.LowPass(gain=2.0, tau_s=1.0, dt_s=0.01)
    y = lp.run([1.0] * 2000)
    a = 0.01 / 1.01
    assert y[0] == pytest.approx(2.0 * a, abs=1e-15)
    assert y[-1] == pytest.approx(2.0, abs=1e-6)


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda: rehab.control.ThesisHybrid(dt_s=0.002, trigger={"thresh": 1.0}), "trigger.thresh"),
        (lambda: rehab.control.ThesisHybrid(dt_s=0.002, nope=1), "nope"),
        (lambda: rehab.control.ThesisHybrid(dt_s=0.002, mode="lazy"), "mode"),
        (lambda: rehab.control.ThesisHybrid(dt_s=0.002, deadband_m="x"), "deadband_m"),
        (lambda: rehab.control.ThesisHybrid(dt_s=0.002, deadband_m=float("nan")), "deadband_m"),
        (lambda: rehab.control.ThesisHybrid(dt_s=0.002, path={"radius_m": -1.0}), "radius_m"),
        (lambda: rehab.control.ThesisHybrid(dt_s=0.002, force_law={"kind": "bang"}), "force_law.kind"),
        (lambda: rehab.control.Supervisor(dt_s=0.002, torque_limit_nm=[1, 2, 3]), "torque_limit_nm"),
        (lambda: rehab.control.Supervisor(dt_s=0.002, workspace={"kind": "box", "min_m": [0, 0]}), "workspace.min_m"),
        (lambda: rehab.control.Trigger(dt_s=0.002, mean_window=1000), "mean_window"),
        (lambda: rehab.control.Trigger(dt_s=0.002, enabled=1), "enabled"),
        (lambda: rehab.control.JointId(omega_rad_per_s=[1.0] * 5), "omega_rad_per_s"),
        (lambda: rehab.control.JointId(omega_rad_per_s=[1.0] * 6).step(Q, Q, Q, Q, [np.nan] * 6), "qdd_ref"),
        (lambda: rehab.control.JointId(omega_rad_per_s=[1.0] * 6).run(np.zeros((3, 6)), np.zeros((3, 5)), np.zeros((3, 6)), np.zeros((3, 6)), np.zeros((3, 6))), "qd"),
        (lambda: rehab.control.TaskId(omega_rad_per_s=[1.0] * 6).step(Q, Q, [0, 0, 0], np.eye(2), np.zeros(6), np.zeros(6)), "rotation"),
        (lambda: rehab.control.Admittance(mass_kg=[0.0] * 3, damping_n_s_per_m=[1.0] * 3, stiffness_n_per_m=[1.0] * 3, dt_s=0.001, x0_m=[0, 0, 0]), "mass_kg"),
    ],
)
def test_configuration_errors_name_the_field(call, field):
    with pytest.raises(InvalidInputError) as e:
        call()
    assert field in str(e.value), str(e.value)
    assert isinstance(e.value, ValueError)


def test_every_batch_run_equals_stepping():
    """Every controller's run(...) over a recorded signal equals its step(...) sample by sample."""
    k = 40
    q = np.tile(Q, (k, 1)) + RNG.normal(0, 0.02, (k, 6))
    qd = RNG.normal(0, 0.1, (k, 6))
    z6, z3 = np.zeros((k, 6)), np.zeros((k, 3))
    pose = UR5.forward_kinematics(Q)
    pos, rot = np.tile(pose[:3, 3], (k, 1)), np.tile(pose[:3, :3], (k, 1, 1))
    w = RNG.normal(0, 2.0, (k, 6))

    def same(make, args, pick=None):
        a, b = make(), make()
        batch = a.run(*args)
        singles = [b.step(*(x[i] for x in args)) for i in range(k)]
        if pick is None:
            np.testing.assert_array_equal(batch, np.array(singles))
        else:
            got, want = pick(batch, singles)
            np.testing.assert_array_equal(got, want)

    same(lambda: rehab.control.RaibertCraig(omega_rad_per_s=[10.0] * 6, kf=0.5, force_select=[1, 1, 0, 1, 1, 1]), (q, qd, pos, rot, z6, z6, w, z6))
    same(lambda: rehab.control.WedelSaridis(omega_rad_per_s=[10.0] * 6, kf=0.5), (q, qd, q, z6, z6, w, z6))
    m3 = dict(mass_kg=[2.0] * 3, damping_n_s_per_m=[30.0] * 3, stiffness_n_per_m=[400.0] * 3)
    x3 = RNG.normal(0, 0.01, (k, 3))
    same(lambda: rehab.control.Impedance(**m3), (x3, z3, z3, z3, z3, x3 * 100))
    same(lambda: rehab.control.SlidingImpedance(dt_s=0.002), (q, qd, q, z6, w))
    same(lambda: rehab.control.KovacsStepan6(gains=[0.01] * 6), (w, rot, z6))
    same(
        lambda: rehab.control.SingularityRobust(dt_s=0.002, omega_task=[10.0] * 6, omega_joint=[20.0] * 6),
        (q, qd, pos, rot, z6, z6),
        lambda b, s: (b["command"], np.array([x["command"] for x in s])),
    )
    same(
        lambda: rehab.control.SingularityRobustRate(dt_s=0.002, k_task=5.0, k_joint=5.0),
        (q, pos, rot, z6),
        lambda b, s: (b["region"], np.array([x["region"] for x in s])),
    )
    traj = np.c_[np.linspace(0, 0.5, 100), np.zeros(100), np.zeros(100)]
    same(
        lambda: rehab.control.Moughamir(traj, max_error_m=0.1),
        (x3, z3, np.tile([1.0, 0.0, 9.81], (k, 1))),
        lambda b, s: (b["accel"], np.array([x["accel"] for x in s])),
    )
    # the supervisor: torques and states sample by sample
    t = np.arange(k) * 0.002
    seq = np.arange(1, k + 1)
    a, b = rehab.control.Supervisor(dt_s=0.002), rehab.control.Supervisor(dt_s=0.002)
    batch = a.run(list(t), q, qd, w * 5, z6, list(seq))
    singles = [b.step(t[i], q[i], qd[i], w[i] * 5, z6[i], int(seq[i])) for i in range(k)]
    np.testing.assert_array_equal(batch["tau_nm"], np.array([s["tau_nm"] for s in singles]))
    assert batch["state"] == [s["state"] for s in singles]


def test_configs_patch_their_preset_through_serde():
    """A config is its preset patched by keyword: nested tables merge, a new `kind` replaces
    the old table, None clears an optional field, and every error names the user's path."""
    h = rehab.control.ThesisHybrid(dt_s=0.002, gravity_ref={"arm_mass_kg": 5.7, "g_m_per_s2": 9.81},
                                   force_law={"anti_windup": "back-calculation", "tt_s": 0.4},
                                   rotation_ref=np.eye(3), path={"radius_m": np.float64(0.12)})
    c = h.config
    assert c["gravity_ref"] == {"arm_mass_kg": 5.7, "g_m_per_s2": 9.81, "along_path": True}
    assert c["force_law"]["kind"] == "pid" and c["force_law"]["tt_s"] == 0.4
    assert c["force_law"]["kp"] == 12.0  # the rest of the preset's PID stays
    np.testing.assert_array_equal(c["rotation_ref"], np.eye(3))
    assert c["path"]["radius_m"] == 0.12 and c["path"]["center_m"].shape == (3,)
    assert rehab.control.ThesisHybrid(**{**c, "gravity_ref": None}).config["gravity_ref"] is None
    # the preset's rotation comes back as rows: the tool's z axis along −y of the base
    np.testing.assert_array_equal(rehab.control.ThesisHybrid.default_config(0.002)["rotation_ref"],
                                  [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    s = rehab.control.Supervisor(dt_s=0.002, workspace={"kind": "sphere", "center_m": [0, 0.4, 0.3], "radius_m": 0.2})
    assert isinstance(s, rehab.control.Supervisor)
    assert rehab.control.Supervisor.default_config(0.002)["taught_norm_n"] is None
    for call, field in [
        (lambda: rehab.control.ThesisHybrid(dt_s=0.002, force_law={"tt_s": 0.4}), "tt_s"),
        (lambda: rehab.control.ThesisHybrid(dt_s=0.002, force_law={"kind": "lowpass", "gain": 2.0}), "tau_s"),
        (lambda: rehab.control.ThesisHybrid(dt_s=0.002, gravity_ref={"arm_mass_kg": 5.7}), "g_m_per_s2"),
        (lambda: rehab.control.ThesisHybrid(dt_s=0.002, path={"center_m": [0.0, np.nan, 0.3]}), "path.center_m[1]"),
        (lambda: rehab.control.ThesisHybrid(dt_s=0.002, trigger={"mean_window": -1}), "trigger.mean_window"),
        (lambda: rehab.control.Supervisor(dt_s=0.002, workspace={"kind": "sphere", "radius_m": 0.2}), "center_m"),
        (lambda: rehab.control.Supervisor(dt_s=0.002, workspace={"kind": "none", "radius_m": 0.2}), "workspace.radius_m"),
        (lambda: rehab.control.ForceLaw(dt_s=0.002, thresh=1.0), "thresh"),
    ]:
        with pytest.raises(InvalidInputError) as e:
            call()
        assert field in str(e.value), str(e.value)


def test_time_and_speed_triggers_from_python():
    """Blokkum §2.3.2's time trigger through Trigger's keywords; the speed trigger, which
    needs the speed along the path, is refused by Trigger (its step takes the force) and by
    ForceLaw, and runs in ThesisHybrid (issue #29)."""
    import rehab

    t = rehab.control.Trigger(dt_s=0.002, source={"kind": "time", "after_s": 1.0})
    active, ref, _ = t.run(np.zeros(1000))
    assert not active[:499].any() and active[499:].all() and ref[-1] == 5.0
    assert "source" in repr(t) and t.config["source"] == {"kind": "time", "after_s": 1.0}
    with pytest.raises(rehab.InvalidInputError, match="speed"):
        rehab.control.Trigger(dt_s=0.002, source={"kind": "speed", "threshold_m_per_s": 0.1})
    with pytest.raises(rehab.InvalidInputError, match="source"):
        rehab.control.Trigger(dt_s=0.002, source={"kind": "time", "after_s": -1.0})
    h = rehab.control.ThesisHybrid(dt_s=0.002, trigger={"source": {"kind": "speed", "threshold_m_per_s": 0.1}})
    assert h.config["trigger"]["source"]["kind"] == "speed"
