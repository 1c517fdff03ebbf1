"""The Python API as its users expect it (issue #28): numpy-forgiving inputs through one
conversion, arguments checked by name, objects that explain themselves and pickle, package
metadata, sweeps with progress and tables."""
import importlib.metadata
import inspect
import pathlib
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rehab
from rehab import InvalidInputError

ROOT = pathlib.Path(__file__).resolve().parents[2]
UR5 = rehab.Robot.ur5()
ROT = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])

# --- one conversion for every array argument ------------------------------------------------

# values exact in float32, so the float32 form carries the same numbers
f32 = st.floats(-3.0, 3.0, width=32, allow_nan=False)


def vec(n):
    return st.lists(f32, min_size=n, max_size=n).map(lambda v: np.array(v, dtype=np.float64))


def mat(k, n):
    return st.lists(st.lists(f32, min_size=n, max_size=n), min_size=k, max_size=k).map(
        lambda v: np.array(v, dtype=np.float64))


def forms(a):
    """The same numbers as other array-likes: lists, float32, non-contiguous and Fortran
    views, read-only arrays, and ints where the values are whole."""
    out = {
        "list": a.tolist(),
        "strided": np.repeat(a, 2, axis=-1)[..., ::2],
        "fortran": np.asfortranarray(a),
    }
    if np.array_equal(a.astype(np.float32).astype(np.float64), a):
        out["float32"] = a.astype(np.float32)
    ro = a.copy()
    ro.flags.writeable = False
    out["read-only"] = ro
    if np.all(a == np.round(a)):
        out["int64"] = a.astype(np.int64)
        out["int32"] = a.astype(np.int32)
    return out


def same(x, y):
    if isinstance(x, dict):
        assert x.keys() == y.keys()
        for k in x:
            same(x[k], y[k])
    elif isinstance(x, tuple):
        for u, v in zip(x, y):
            same(u, v)
    else:
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


# (name, strategy of the float64 arguments, call) for every entry point that takes arrays
ENTRY_POINTS = [
    ("Robot.forward_kinematics", st.tuples(vec(6)), lambda q: UR5.forward_kinematics(q)),
    ("Robot.jacobian", st.tuples(vec(6)), lambda q: UR5.jacobian(q)),
    ("Robot.gravity", st.tuples(vec(6)), lambda q: UR5.gravity(q)),
    ("Robot.mass_matrix", st.tuples(vec(6)), lambda q: UR5.mass_matrix(q)),
    ("Robot.coriolis", st.tuples(vec(6), vec(6)), lambda q, v: UR5.coriolis(q, v)),
    ("Robot.rnea", st.tuples(vec(6), vec(6), vec(6)), lambda q, v, a: UR5.rnea(q, v, a)),
    ("Robot.forward_dynamics", st.tuples(vec(6), vec(6), vec(6)), lambda q, v, t: UR5.forward_dynamics(q, v, t)),
    ("Robot.singularity", st.tuples(vec(6)), lambda q: UR5.singularity(q)),
    ("Robot.forward_kinematics_batch", st.tuples(mat(3, 6)), lambda q: UR5.forward_kinematics_batch(q)),
    ("Robot.jacobian_batch", st.tuples(mat(3, 6)), lambda q: UR5.jacobian_batch(q)),
    ("Robot.gravity_batch", st.tuples(mat(3, 6)), lambda q: UR5.gravity_batch(q)),
    ("Robot.mass_matrix_batch", st.tuples(mat(3, 6)), lambda q: UR5.mass_matrix_batch(q)),
    ("Robot.coriolis_batch", st.tuples(mat(3, 6), mat(3, 6)), lambda q, v: UR5.coriolis_batch(q, v)),
    ("Robot.rnea_batch", st.tuples(mat(3, 6), mat(3, 6), mat(3, 6)), lambda q, v, a: UR5.rnea_batch(q, v, a)),
    ("Robot.forward_dynamics_batch", st.tuples(mat(3, 6), mat(3, 6), mat(3, 6)),
     lambda q, v, t: UR5.forward_dynamics_batch(q, v, t)),
    ("Pid.run", st.tuples(st.lists(f32, min_size=1, max_size=20).map(np.array)),
     lambda e: rehab.control.Pid(kp=2.0, ki=1.0, dt_s=0.01).run(e)),
    ("JointId.step", st.tuples(vec(6), vec(6), vec(6)),
     lambda q, v, r: rehab.control.JointId(omega_rad_per_s=[10.0] * 6).step(q, v, r, v, v)),
    ("JointId.run", st.tuples(mat(4, 6), mat(4, 6), mat(4, 6)),
     lambda q, v, r: rehab.control.JointId(omega_rad_per_s=[10.0] * 6).run(q, v, r, v, v)),
    ("JointId(omega_rad_per_s=)", st.tuples(vec(6).map(lambda w: np.abs(w) + 1.0)),
     lambda w: rehab.control.JointId(omega_rad_per_s=w).step(np.zeros(6), np.zeros(6), np.ones(6), np.zeros(6), np.zeros(6))),
    ("TaskId.step", st.tuples(vec(6), vec(3), vec(6)),
     lambda q, p, t: rehab.control.TaskId(omega_rad_per_s=[10.0] * 6).step(q, t, p, ROT, t, t)),
    ("Impedance(...)", st.tuples(vec(3).map(lambda m: np.abs(m) + 0.5)),
     lambda m: rehab.control.Impedance(mass_kg=m, damping_n_s_per_m=m, stiffness_n_per_m=m).step(m, m, m, m, m, m)),
    ("sampled_loop", st.tuples(st.floats(100.0, 2000.0, width=32).map(lambda s: np.array([[0.0, 1.0], [-s, 0.0]]))),
     lambda a: rehab.analysis.sampled_loop(a, np.array([[0.0], [1 / 3.0]]), np.array([[1200.0, 0.0]]),
                                           law="p", kp=0.001, tau=0.01)),
]


@pytest.mark.parametrize("name,args,call", ENTRY_POINTS, ids=[e[0] for e in ENTRY_POINTS])
@settings(max_examples=15, deadline=None)
@given(data=st.data())
def test_every_array_argument_takes_any_array_like_of_numbers(name, args, call, data):
    a = data.draw(args)
    ref = call(*a)
    for label in forms(a[0]):
        converted = [forms(x)[label] if label in forms(x) else x for x in a]
        same(call(*converted), ref)


def test_sampled_loop_takes_int_and_list_matrices():
    """The issue's case: int arrays once raised 'type mismatch: from=int64, to=float64'."""
    a, b, c = np.array([[0, 1], [-400, 0]]), np.array([[0], [1]]), np.array([[1200, 0]])
    ref = rehab.analysis.sampled_loop(a.astype(float), b.astype(float), c.astype(float), kp=1e-4, tau=0.01)
    for args in [(a, b, c), (a.tolist(), b.tolist(), c.tolist())]:
        got = rehab.analysis.sampled_loop(*args, kp=1e-4, tau=0.01)
        assert got["spectral_radius"] == ref["spectral_radius"]


@pytest.mark.parametrize("bad,what", [
    (np.array(["a"] * 6), "dtype <U1"),
    (np.ones(6, dtype=bool), "dtype bool"),
    (np.ones(6, dtype=complex), "dtype complex128"),
    ("qqqqqq", "dtype <U6"),
    ([[1.0, 2.0], [3.0]], "list"),
    (None, "dtype object"),
])
def test_what_is_not_numbers_is_refused_naming_the_argument_and_its_shape(bad, what):
    for call, arg, shape in [(UR5.gravity, "q", "(6,)"), (UR5.gravity_batch, "q", "(K, 6)")]:
        with pytest.raises(InvalidInputError) as e:
            call(bad)
        assert f"`{arg}`" in str(e.value) and shape in str(e.value) and what in str(e.value), str(e.value)


def test_a_wrong_shape_is_refused_with_the_shape_it_wants():
    with pytest.raises(InvalidInputError, match=r"`q` must have shape \(K, 6\), got \[3, 5\]"):
        UR5.gravity_batch(np.zeros((3, 5), dtype=np.int64))
    with pytest.raises(InvalidInputError, match=r"`rotation` must have shape \(3, 3\)"):
        rehab.control.TaskId(omega_rad_per_s=[1.0] * 6).step(np.zeros(6), np.zeros(6), np.zeros(3), np.eye(2),
                                                            np.zeros(6), np.zeros(6))
    with pytest.raises(InvalidInputError, match=r"`a` must have shape \(R, C\)"):
        rehab.analysis.sampled_loop(np.zeros(3), np.zeros((2, 1)), np.zeros((1, 2)), tau=0.01)


# --- tuple arguments, scenario paths and sweep parameters, checked by name ----------------

@pytest.mark.parametrize("x,msg", [
    (("kp", 0, 0.05), r"`x` must be a tuple \(name, start, stop, n\).*got 3 items"),
    ("kp", r"`x` must be a tuple .*got a string"),
    ((1, 0, 0.05, 10), r"`x\[0\]` \(the parameter's name\) must be a string"),
    (("kp", "a", 0.05, 10), r"`x\[1\]` \(start\) must be a number"),
    (("kp", 0, 0.05, 2.5), r"`x\[3\]` \(n, the number of points\) must be an integer"),
    (("tau", 0.01, 0.05, 10), r"`x` and `y` are both `tau`"),
])
def test_chart_axes_are_checked_by_name(x, msg):
    with pytest.raises(InvalidInputError, match=msg):
        rehab.analysis.chart(x, ("tau", 0.01, 0.05, 10))


def test_chart_takes_numpy_numbers_in_its_axes():
    ref = rehab.analysis.chart(("kp", 0.0, 0.05, 5), ("tau", 0.01, 0.05, 4))
    got = rehab.analysis.chart(["kp", np.float32(0.0), np.float64(0.05), np.int64(5)], ("tau", 0.01, 0.05, 4))
    np.testing.assert_array_equal(ref["spectral_radius"], got["spectral_radius"])


def test_a_scenario_path_is_a_path_whatever_its_suffix(tmp_path):
    text = (ROOT / "scenarios" / "teaching_in_stable.toml").read_text()
    for name in ["teaching", "teaching.TOML", "teaching.cfg"]:
        p = tmp_path / name
        p.write_text(text)
        s = rehab.sim.summary(str(p), overrides={"session.duration_s": 0.05})
        assert s["kind"] == "kovacs-stepan"
    for missing in ["no-such.toml", "no-such.TOML", str(tmp_path / "gone.toml")]:
        with pytest.raises(FileNotFoundError, match="no-such|gone"):
            rehab.sim.summary(missing)
    with pytest.raises(FileNotFoundError):
        rehab.sim.summary(tmp_path / "gone")


@pytest.mark.parametrize("params,msg", [
    ([1, 2], r"`params\[0\]` = 1 \(int\): each parameter set must be a dict"),
    (5, r"`params` = 5: expected a list of dicts"),
    ({"controller.kp": 0.01}, r"`params\['controller.kp'\]` = 0.01: a grid's axis must be a list"),
])
def test_sweep_parameters_are_checked_by_name(params, msg):
    with pytest.raises(InvalidInputError, match=msg):
        rehab.sweep(lambda **p: p, params)


# --- objects that explain themselves -----------------------------------------------------

def _classes():
    out = [getattr(rehab.control, n) for n in rehab.control.__all__ if isinstance(getattr(rehab.control, n), type)]
    return out + [rehab.analysis.TeachingIn]


@pytest.mark.parametrize("cls", _classes(), ids=lambda c: c.__name__)
def test_signatures_show_real_defaults(cls):
    sig = inspect.signature(cls)
    for p in sig.parameters.values():
        assert p.default is not Ellipsis, (cls.__name__, p)


TRAJ = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0]])
BUILT = [
    (lambda: rehab.control.Pid(kp=2.0, ki=1.0, dt_s=0.01, out_max=5.0), lambda c: c.run(np.linspace(0, 3, 50))),
    (lambda: rehab.control.KovacsStepan(kp_s_per_kg=0.01), lambda c: c.run(np.linspace(0, 3, 50), np.zeros(50))),
    (lambda: rehab.control.LowPass(tau_s=0.1, dt_s=0.01), lambda c: c.run(np.linspace(0, 3, 50))),
    (lambda: rehab.control.JointId(omega_rad_per_s=[20.0] * 6, robot=rehab.Robot.ur5(bare=True)),
     lambda c: c.step(np.full(6, 0.3), np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6))),
    (lambda: rehab.control.TaskId(omega_rad_per_s=[10.0] * 6),
     lambda c: c.step(np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0]), np.zeros(6), np.array([0.1, 0.4, 0.3]), ROT,
                      np.zeros(6), np.zeros(6))),
    (lambda: rehab.control.Impedance(mass_kg=[1.0] * 3, damping_n_s_per_m=[20.0] * 3, stiffness_n_per_m=[100.0] * 3),
     lambda c: c.step(np.ones(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.ones(3))),
    (lambda: rehab.control.Moughamir(TRAJ, max_error_m=0.05),
     lambda c: c.step(np.array([0.05, 0.0, 0.0]), np.zeros(3), np.ones(3))),
    (lambda: rehab.control.Supervisor(dt_s=0.002, tcp_speed_limit_m_per_s=0.2),
     lambda c: c.step(0.0, np.full(6, 0.3), np.zeros(6), np.ones(6), np.zeros(6), 1)),
    (lambda: rehab.control.SlidingImpedance(dt_s=0.002, k=[20.0] * 6),
     lambda c: c.step(np.full(6, 0.3), np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6))),
    (lambda: rehab.control.ThesisHybrid(dt_s=0.002), None),
    (lambda: rehab.control.StabilityGuard(m2_kg=3.0, tau_s=0.03, kp_nominal_s_per_kg=0.02), None),
    (lambda: rehab.analysis.TeachingIn(m2=3.0, s2=1200.0, tau=0.03), lambda t: (t.critical_gain, t.multipliers(0.01))),
]


@pytest.mark.parametrize("make,use", BUILT, ids=lambda x: "" if x is None else getattr(x, "__name__", ""))
def test_a_repr_shows_the_configuration_and_a_pickle_rebuilds_it(make, use):
    c = make()
    r = repr(c)
    assert " object at 0x" not in r and r.startswith(type(c).__name__ + "(")
    back = pickle.loads(pickle.dumps(c))
    assert type(back) is type(c) and repr(back) == r
    if use is not None:
        same(use(back), use(make()))


def test_set_gains_shows_in_the_repr_and_the_pickle():
    p = rehab.control.Pid(kp=1.0, dt_s=0.01)
    p.set_gains(3.0, 2.0, 0.0)
    assert "kp=3.0, ki=2.0" in repr(p)
    fresh = rehab.control.Pid(kp=3.0, ki=2.0, dt_s=0.01)
    same(pickle.loads(pickle.dumps(p)).run(np.ones(10)), fresh.run(np.ones(10)))


def _remote(controller, robot, q):
    """Runs on a Dask worker: the objects arrived pickled."""
    z = np.zeros(6)
    return controller.step(q, z, q, z, z), robot.gravity(q), repr(robot)


def test_a_pickled_controller_and_robot_run_on_a_dask_worker():
    distributed = pytest.importorskip("distributed")
    robot = rehab.Robot.from_urdf(str(ROOT / "urdf" / "ur5.urdf"), tip="orthosis")
    ctrl = rehab.control.JointId(omega_rad_per_s=[20.0] * 6, robot=robot)
    q = np.array([0.3, -1.2, 1.4, -1.6, -1.5, 0.2])
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        with distributed.Client(cl) as client:
            tau, g, r = client.submit(_remote, ctrl, robot, q).result()
    z = np.zeros(6)
    np.testing.assert_array_equal(tau, ctrl.step(q, z, q, z, z))
    np.testing.assert_array_equal(g, robot.gravity(q))
    assert r == repr(robot)


def test_version_and_package_metadata():
    assert rehab.__version__ == importlib.metadata.version("rehab")
    md = importlib.metadata.metadata("rehab")
    assert "force control" in md["Summary"]
    urls = dict(u.split(", ", 1) for u in md.get_all("Project-URL"))
    assert urls["Homepage"].startswith("https://") and "Repository" in urls and "Documentation" in urls
    assert md["Requires-Python"] == ">=3.10"
    assert "rehab" in (md.get_payload() or md["Description"] or "")


# --- sweeps: progress and a table ----------------------------------------------------------

def _square(x):
    return {"y": x * x, "nested": {"z": -x}}


def test_a_sweep_reports_progress_and_gives_a_table(capsys):
    seen = []
    params = [{"x": float(i)} for i in range(7)]
    pairs = rehab.sweep(_square, params, executor=None, chunksize=2, progress=lambda d, n: seen.append((d, n)))
    assert seen[0] == (0, 7) and seen[-1] == (7, 7) and [d for d, _ in seen] == sorted(d for d, _ in seen)
    df = rehab.sweep(_square, params, chunksize=3, progress=True, as_frame=True)
    assert "7/7" in capsys.readouterr().err
    assert list(df.columns) == ["x", "y", "nested.z"] and len(df) == 7
    np.testing.assert_array_equal(df["y"], [p["x"] ** 2 for p in params])
    assert rehab.to_frame(pairs).equals(df)


def test_a_scenario_sweep_is_one_row_per_session():
    df = rehab.sweep(None, {"controller.reference_n": [5.0, 10.0], "session.duration_s": [0.1]}, as_frame=True)
    assert len(df) == 2 and list(df["controller.reference_n"]) == [5.0, 10.0]
    assert {"simulated_s", "safety_state", "kind"} <= set(df.columns)
    np.testing.assert_allclose(df["simulated_s"], 0.1)


# --- the summary's schema -------------------------------------------------------------------

def _keys(d, prefix=""):
    out = set()
    for k, v in d.items():
        out.add(prefix + k)
        if isinstance(v, dict) and k != "messages":
            out |= _keys(v, prefix + k + ".")
    return out


@pytest.mark.parametrize("scenario", sorted(p.name for p in (ROOT / "scenarios").glob("*.toml") if not p.name.startswith("ur_")))
def test_every_summary_key_is_documented_and_every_documented_key_is_there(scenario):
    # short sessions, but the ones whose protocol needs its length (the isometric pushes, a
    # teaching-in before its replay) run as shipped
    long = scenario.startswith(("isometric", "teaching_then"))
    s = rehab.sim.summary(str(ROOT / "scenarios" / scenario), overrides=None if long else {"session.duration_s": 0.3})
    documented = {f["name"] for f in rehab.sim.fields(s["kind"])}
    keys = _keys(s)
    assert keys - documented == set(), scenario
    # what a simulated session leaves out: the robot's section, and a guard not enabled
    missing = documented - keys
    assert all(m == "robot" or m.startswith("robot.") or m.startswith("guard") for m in missing), missing


def test_fields_explain_the_score():
    score = next(f for f in rehab.sim.fields("thesis-hybrid") if f["name"] == "score")
    assert "scores 0" in score["description"] and "[points, 0–100]" in score["description"]
    with pytest.raises(InvalidInputError, match="thesis-hybrid"):
        rehab.sim.fields("no-such-kind")


# --- plots -----------------------------------------------------------------------------------

OVERVIEWS = {  # scenario (None: the default), seconds, the panels the kind shows
    None: (3.0, ["flange path (base frame)", "forces", "radial error", "triggered assistance", "safety state"]),
    "teaching_in_oscillating.toml": (2.0, ["flange path (base frame)", "forces", "teaching-in speed", "safety state"]),
    "moughamir_flexion_10cm.toml": (1.0, ["flange path (base frame)", "distance to x_d", "safety state"]),
    "isometric_8_directions.toml": (None, ["flange path (base frame)", "forces", "safety state"]),
    "teaching_then_replay.toml": (None, ["flange path (base frame)", "forces", "tracking error", "safety state"]),
}


@pytest.mark.parametrize("scenario", list(OVERVIEWS), ids=lambda s: s or "default")
def test_the_overview_shows_the_kinds_panels_and_no_empty_one(scenario):
    """Every panel draws finite data, every legend entry is a drawn line, no tick label is
    under 8 pt, and the panels are the kind's (issue #28)."""
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    seconds, titles = OVERVIEWS[scenario]
    path = str(ROOT / "scenarios" / scenario) if scenario else None
    r = rehab.sim.run(path, overrides={"session.duration_s": seconds} if seconds else None)
    fig = rehab.plot.session_overview(r)
    main = [a for a in fig.axes if a.get_title()]
    assert [a.get_title() for a in main] == titles
    for ax in fig.axes:
        lines = [ln for ln in ax.get_lines() if np.isfinite(np.asarray(ln.get_ydata(), float)).any()]
        assert lines or not ax.get_title(), ax.get_title()
        legend = ax.get_legend()
        if legend is not None:
            drawn = {ln.get_label() for ln in lines}
            assert {t.get_text() for t in legend.get_texts()} <= drawn
        for label in ax.get_xticklabels() + ax.get_yticklabels():
            assert label.get_fontsize() >= 8
    if scenario == "teaching_in_oscillating.toml":
        forces = next(a for a in main if a.get_title() == "forces")
        assert [t.get_text() for t in forces.get_legend().get_texts()] == ["sensed axial force"]
        assert "along the sensor's axis" in forces.get_ylabel()
    if scenario is None:
        forces = next(a for a in main if a.get_title() == "forces")
        ref = next(ln for ln in forces.get_lines() if ln.get_label() == "reference")
        total = next(ln for ln in forces.get_lines() if ln.get_label().startswith("total"))
        # the reference is drawn dashed over the broader total: neither hides the other
        assert ref.get_linestyle() == "--" and ref.get_zorder() > total.get_zorder()
        assert total.get_linewidth() > ref.get_linewidth()
    matplotlib.pyplot.close(fig)


@pytest.mark.parametrize("x,y", [(("gamma", 0.05, 2.0, 40), ("p", -1.0, 1.5, 40)),
                                 (("tau", 0.002, 0.05, 40), ("kp", 0.0005, 0.05, 40))])
def test_the_stability_chart_draws_any_chart_with_labelled_contours(x, y):
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    fig, ax, c = rehab.plot.stability_chart(x, y)
    assert (c["x_name"], c["y_name"]) == (x[0], y[0])
    assert ax.get_xlabel() == rehab.plot.AXIS_LABELS[x[0]] and ax.get_ylabel() == rehab.plot.AXIS_LABELS[y[0]]
    assert any(t.get_text().startswith("ρ = ") for t in ax.texts), "contours unlabelled"
    # the same drawing from a chart computed beforehand
    fig2, ax2, c2 = rehab.plot.stability_chart(chart=rehab.analysis.chart(x, y))
    np.testing.assert_array_equal(c2["spectral_radius"], c["spectral_radius"])
    for label in ax.get_xticklabels() + ax.get_yticklabels():
        assert label.get_fontsize() >= 8
    matplotlib.pyplot.close(fig)
    matplotlib.pyplot.close(fig2)
