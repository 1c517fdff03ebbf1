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
        "log": {"zstd": np.bool_(True)},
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
        assert len(fig.axes) == 4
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
