"""Hypothesis over every public entry point (issue #15): each call gives a result or a named
error (a RehabError subclass, or TypeError for a wrong type), never a crash, a hang or another
exception; a returned number is finite (a NaN input is refused or flagged, never passed on);
an IK result reproduces its pose to 1e-9 or raises UnreachableError.

Examples per entry point: ``REHAB_FUZZ_EXAMPLES`` (default 200, what CI runs). The outcome
counts are printed at the end of the session (``pytest -s``) and quoted in the README."""
import collections
import math
import os
import pathlib

import numpy as np
import pytest

rehab = pytest.importorskip("rehab")
hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

EXAMPLES = int(os.environ.get("REHAB_FUZZ_EXAMPLES", "200"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                suppress_health_check=list(HealthCheck))
OUTCOMES: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
UR5 = (pathlib.Path(__file__).resolve().parents[2] / "urdf" / "ur5.urdf").read_text()

# floats a user might pass: tame values, edges, and garbage
tame = st.floats(-1e3, 1e3, allow_nan=False)
nasty = st.one_of(
    tame,
    st.sampled_from([0.0, -0.0, 1e-300, -1.0, 1e300, -1e300, math.nan, math.inf, -math.inf]),
    st.floats(allow_nan=True, allow_infinity=True),
)
positive = st.one_of(st.floats(1e-4, 1e4), nasty)
counts = st.one_of(st.integers(-3, 6), st.sampled_from([2**40, -(2**40)]))


def vec(n=6, elements=nasty):
    """A vector of n (or a wrong length), or a scalar, or a string."""
    return st.one_of(
        st.lists(elements, min_size=n, max_size=n).map(np.array),
        st.lists(elements, min_size=0, max_size=n + 2).map(np.array),
        elements,
        st.just("six"),
    )


def rows(n, k_max=4, elements=nasty):
    return st.integers(0, k_max).flatmap(
        lambda k: st.lists(st.lists(elements, min_size=n, max_size=n), min_size=k, max_size=k)
        .map(lambda r: np.array(r, dtype=float).reshape(k, n))
    )


def _finite(x, path="result"):
    """Every number in a result is finite (bools, strings, None and complex parts included)."""
    if x is None or isinstance(x, (bool, str, np.bool_)):
        return
    if isinstance(x, dict):
        for k, v in x.items():
            _finite(v, f"{path}[{k!r}]")
    elif isinstance(x, (list, tuple)):
        for i, v in enumerate(x):
            _finite(v, f"{path}[{i}]")
    elif isinstance(x, np.ndarray):
        if x.dtype.kind in "fc":
            assert np.isfinite(x).all(), f"{path} holds a non-finite value"
    elif isinstance(x, (int, np.integer)):
        return
    elif isinstance(x, (float, complex, np.floating, np.complexfloating)):
        assert np.isfinite(x), f"{path} = {x}"
    elif isinstance(x, rehab.Robot) or hasattr(x, "step") or hasattr(x, "omega_n"):
        return
    else:
        raise AssertionError(f"{path}: unexpected result type {type(x).__name__}")


def outcome(name, call, check=None):
    """Run `call`: a finite result (passed to `check`), or a named error. Counted."""
    try:
        r = call()
    except rehab.RehabError as e:
        assert str(e), f"{name}: an error without a message"
        OUTCOMES[name][type(e).__name__] += 1
        return None
    except TypeError as e:
        assert str(e)
        OUTCOMES[name]["TypeError"] += 1
        return None
    _finite(r, name)
    if check is not None:
        check(r)
    OUTCOMES[name]["result"] += 1
    return r


@pytest.fixture(scope="session", autouse=True)
def _report():
    yield
    if OUTCOMES:
        total = sum(sum(c.values()) for c in OUTCOMES.values())
        print(f"\nfuzz: {len(OUTCOMES)} entry points, {total} cases")
        for name, c in sorted(OUTCOMES.items()):
            print(f"  {name}: " + ", ".join(f"{k} {v}" for k, v in sorted(c.items())))


# ---------------------------------------------------------------- analysis


@FUZZ
@given(m2=positive, s2=positive, tau=positive, s1=st.one_of(st.none(), positive), kp=nasty)
def test_teaching_in(m2, s2, tau, s1, kp):
    ti = outcome("TeachingIn", lambda: rehab.analysis.TeachingIn(m2=m2, s2=s2, tau=tau, s1=s1))
    if ti is None:
        return
    for attr in ("omega_n", "gamma", "stiffness_limit", "critical_gain", "ns_omega",
                 "ns_frequency_hz"):
        outcome(f"TeachingIn.{attr}", lambda: getattr(ti, attr))
    for m in ("p", "multipliers", "spectral_radius", "is_stable", "force_error_ratio"):
        outcome(f"TeachingIn.{m}", lambda: getattr(ti, m)(kp))


@FUZZ
@given(kp=nasty, force=nasty, duration=st.one_of(st.floats(1e-3, 2.0), nasty),
       substeps=counts, tau=st.floats(0.005, 0.1))
def test_teaching_in_simulate(kp, force, duration, substeps, tau):
    ti = rehab.analysis.TeachingIn(m2=3.0, s2=1200.0, tau=tau)
    outcome("TeachingIn.simulate", lambda: ti.simulate(kp, force, duration, substeps=substeps))


axis = st.tuples(
    st.sampled_from(["gamma", "p", "tau", "kp", "s2", "m2", "delay", "bogus"]),
    nasty, nasty, st.integers(-1, 4),
)


@FUZZ
@given(x=axis, y=axis, kp=nasty, delay=counts,
       method=st.sampled_from(["closed-form", "eigen", "general", "nope"]))
def test_chart(x, y, kp, delay, method):
    delay = min(delay, 8) if delay < 100 else delay
    outcome("chart", lambda: rehab.analysis.chart(x, y, kp=kp, delay=delay, method=method))


@FUZZ
@given(n=st.integers(1, 3), data=st.data(),
       law=st.sampled_from(["p", "pi", "pid", "kovacs-stepan", "bogus"]),
       kp=nasty, tau=positive, delay=counts, free_modes=counts)
def test_sampled_loop(n, data, law, kp, tau, delay, free_modes):
    a = data.draw(rows(n, n, tame).filter(lambda m: m.shape[0] == n))
    b = data.draw(rows(1, n, tame).filter(lambda m: m.shape[0] == n))
    c = data.draw(rows(n, 1, nasty).filter(lambda m: m.shape[0] == 1))
    outcome("sampled_loop", lambda: rehab.analysis.sampled_loop(
        a, b, c, law=law, kp=kp, tau=tau, delay=min(delay, 4), free_modes=free_modes))


@FUZZ
@given(kp=nasty, lo=positive, hi=positive, points=st.integers(-1, 3),
       delays=st.lists(st.integers(-1, 3), max_size=2))
def test_certify(kp, lo, hi, points, delays):
    # an SDP per accepted case (most are refused by the interval checks first)
    outcome("certify", lambda: rehab.analysis.certify(
        m2=3.0, kp=kp, tau=0.03, s2_range=(lo, hi), delays=delays or [1], points=points))


# ---------------------------------------------------------------- the arm

ARM = rehab.Robot.ur5()


@FUZZ
@given(q=vec(), qd=vec(), x=vec())
def test_robot(q, qd, x):
    for name, call in [
        ("forward_kinematics", lambda: ARM.forward_kinematics(q)),
        ("jacobian", lambda: ARM.jacobian(q)),
        ("mass_matrix", lambda: ARM.mass_matrix(q)),
        ("gravity", lambda: ARM.gravity(q)),
        ("coriolis", lambda: ARM.coriolis(q, qd)),
        ("rnea", lambda: ARM.rnea(q, qd, x)),
        ("forward_dynamics", lambda: ARM.forward_dynamics(q, qd, x)),
        ("singularity", lambda: ARM.singularity(q)),
    ]:
        outcome(f"Robot.{name}", call)


@FUZZ
@given(q=rows(6), qd=rows(6), x=rows(6))
def test_robot_batches(q, qd, x):
    for name, call in [
        ("forward_kinematics_batch", lambda: ARM.forward_kinematics_batch(q)),
        ("jacobian_batch", lambda: ARM.jacobian_batch(q)),
        ("mass_matrix_batch", lambda: ARM.mass_matrix_batch(q)),
        ("gravity_batch", lambda: ARM.gravity_batch(q)),
        ("coriolis_batch", lambda: ARM.coriolis_batch(q, qd)),
        ("rnea_batch", lambda: ARM.rnea_batch(q, qd, x)),
        ("forward_dynamics_batch", lambda: ARM.forward_dynamics_batch(q, qd, x)),
    ]:
        outcome(f"Robot.{name}", call)


@FUZZ
@given(q=st.lists(st.floats(-math.pi, math.pi), min_size=6, max_size=6).map(np.array),
       seed=vec(6, st.floats(-4.0, 4.0)), noise=st.floats(0.0, 1.0),
       garbage=st.sampled_from([None, "scale", "nan", "shift", "far"]),
       tip=st.sampled_from(["tool0", "orthosis", "ft_sensor"]))
def test_inverse_kinematics(q, seed, noise, garbage, tip):
    arm = rehab.Robot.from_urdf_str(UR5, tip=tip)
    pose = arm.forward_kinematics(q)
    if garbage == "scale":
        pose[:3, :3] *= 1.0 + noise
    elif garbage == "nan":
        pose[1, 1] = math.nan
    elif garbage == "shift":
        pose[:3, 3] += noise
    elif garbage == "far":
        pose[0, 3] = 1.0 + 3.0 * noise

    def reproduces(sol):
        err = np.abs(arm.forward_kinematics(sol) - pose).max()
        assert err <= 1e-9, f"IK result off by {err}"

    outcome(f"Robot.inverse_kinematics[{tip}]", lambda: arm.inverse_kinematics(pose, seed),
            reproduces)
    if garbage is None and np.shape(seed) == (6,):
        # a pose FK made is reachable: a verified solution, never UnreachableError
        reproduces(arm.inverse_kinematics(pose, seed))


@FUZZ
@given(text=st.one_of(st.text(max_size=200), st.just(UR5[: len(UR5) // 2]),
                      st.just(UR5.replace("revolute", "prismatic"))),
       tip=st.sampled_from(["tool0", "orthosis", "nope", ""]))
def test_from_urdf(text, tip):
    outcome("Robot.from_urdf_str", lambda: rehab.Robot.from_urdf_str(text, tip=tip))


# ---------------------------------------------------------------- controllers

Z6 = np.zeros(6)


def controllers(draw):
    """(name, build, step) of every controller, its arguments drawn."""
    # valid shapes two times in three, so that most cases reach `step`, and garbage otherwise
    f = lambda: draw(nasty)  # noqa: E731
    v = lambda n=6: draw(st.one_of(  # noqa: E731
        st.lists(tame, min_size=n, max_size=n).map(np.array),
        st.lists(tame, min_size=n, max_size=n).map(np.array), vec(n)))
    g = lambda n=6: draw(st.one_of(  # noqa: E731 (gains, masses: positive)
        st.lists(st.floats(0.1, 100.0), min_size=n, max_size=n).map(np.array),
        st.lists(st.floats(0.1, 100.0), min_size=n, max_size=n).map(np.array), vec(n)))
    pos = lambda: draw(positive)  # noqa: E731
    return [
        ("Pid", lambda: rehab.control.Pid(kp=f(), ki=f(), kd=f(), tf_s=pos(), dt_s=pos()),
         lambda c: c.step(f())),
        ("KovacsStepan", lambda: rehab.control.KovacsStepan(kp_s_per_kg=f(),
                                                           delay_samples=draw(counts)),
         lambda c: c.step(f(), f())),
        ("LowPass", lambda: rehab.control.LowPass(gain=f(), tau_s=pos(), dt_s=pos()),
         lambda c: c.step(f())),
        ("ForceLaw", lambda: rehab.control.ForceLaw(dt_s=pos(), reference_n=f(),
                                                    threshold_n=f(), dwell_s=f()),
         lambda c: c.step(f())),
        ("JointId", lambda: rehab.control.JointId(omega_rad_per_s=g()),
         lambda c: c.step(v(), v(), v(), v(), v())),
        ("TaskId", lambda: rehab.control.TaskId(omega_rad_per_s=g(), dls_epsilon=f()),
         lambda c: c.step(v(), v(), v(3), np.eye(3), v(), v())),
        ("Impedance", lambda: rehab.control.Impedance(mass_kg=g(3), damping_n_s_per_m=g(3),
                                                      stiffness_n_per_m=g(3)),
         lambda c: c.step(v(3), v(3), v(3), v(3), v(3), v(3))),
        ("Admittance", lambda: rehab.control.Admittance(
            mass_kg=g(3), damping_n_s_per_m=g(3), stiffness_n_per_m=g(3), dt_s=pos(),
            x0_m=v(3)),
         lambda c: c.step(v(3))),
        ("StabilityGuard", lambda: rehab.control.StabilityGuard(
            m2_kg=pos(), tau_s=pos(), kp_nominal_s_per_kg=f(), margin=f(),
            table_delay_samples=draw(st.integers(-1, 3))),
         lambda c: c.step(f(), f())),
        ("Trigger", lambda: rehab.control.Trigger(dt_s=pos(), threshold_n=f()),
         lambda c: c.step(f())),
        ("ThesisHybrid", lambda: rehab.control.ThesisHybrid(
            dt_s=pos(), **{draw(st.sampled_from(["deadband_m", "radial_kp_n_per_m",
                                                  "mode_ramp_s", "plane_kd_n_s_per_m"])): f()}),
         lambda c: c.step(v(), v(), v(3))),
        ("SlidingImpedance", lambda: rehab.control.SlidingImpedance(dt_s=pos(), kd=g(), k=g()),
         lambda c: c.step(v(), v(), v(), v(), v())),
        ("KovacsStepan6", lambda: rehab.control.KovacsStepan6(gains=g(),
                                                             delay_samples=draw(counts)),
         lambda c: c.step(v(), np.eye(3), v())),
        ("Supervisor", lambda: rehab.control.Supervisor(dt_s=pos()),
         lambda c: c.step(f(), v(), v(), v(), v(), draw(st.integers(0, 5)))),
        ("Moughamir", lambda: rehab.control.Moughamir(
            np.array(draw(st.lists(st.lists(nasty, min_size=3, max_size=3), min_size=0,
                                   max_size=4)), dtype=float).reshape(-1, 3),
            mass_kg=f(), max_force_n=f(), max_error_m=f()),
         lambda c: c.step(v(3), v(3), v(3))),
    ]


@FUZZ
@given(data=st.data())
def test_controllers(data):
    for name, build, step in controllers(data.draw):
        c = outcome(name, build)
        if c is not None:
            for _ in range(3):
                outcome(f"{name}.step", lambda: step(c))


# ---------------------------------------------------------------- sessions and logs


@FUZZ
@given(path=st.sampled_from(["session.duration_s", "session.dt_s", "session.tau_s",
                             "sensor.noise_n", "patient.force_n", "controller.kp_s_per_kg",
                             "session.delay_samples", "nonsense.field"]),
       value=st.one_of(nasty, counts, st.text(max_size=5), st.booleans()))
def test_sim_summary(path, value):
    # the teaching scenario, short; one field set to anything (the accepted ones run a
    # session of at most 0.2 s)
    sc = {"session": {"duration_s": 0.05}, "controller": {"kind": "kovacs-stepan"},
          "patient": {"kind": "constant"}}
    if path == "session.duration_s" and isinstance(value, (int, float)) and value > 0.2:
        value = 0.2
    outcome("sim.summary", lambda: rehab.sim.summary(sc, overrides={path: value}))


@FUZZ
@given(blob=st.binary(max_size=300), prefix=st.booleans())
def test_read_mcap(tmp_path_factory, blob, prefix):
    p = tmp_path_factory.mktemp("mcap") / "x.mcap"
    p.write_bytes((b"\x89MCAP0\r\n" if prefix else b"") + blob)
    outcome("io.read_mcap", lambda: rehab.io.read_mcap(str(p), frames=False))
