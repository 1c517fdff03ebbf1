"""The examples in examples/ run as smoke tests (non-interactive backend, short sessions) and
write their figures; their printed numbers are checked against the analysis."""
import os
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["stability_chart.py", "four_patients.py", "teaching_in.py", "overview.py"])
def test_example_runs(name, tmp_path):
    pytest.importorskip("matplotlib")
    env = {**os.environ, "MPLBACKEND": "Agg", "REHAB_QUICK": "1"}
    out = tmp_path / "out"  # not there yet: the example creates it, as the README's out/
    r = subprocess.run([sys.executable, str(ROOT / "examples" / name), str(out)], env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    png = out / name.replace(".py", ".png")
    assert png.exists() and png.stat().st_size > 10_000
    if name == "stability_chart.py":
        assert "kp_crit = 0.024362 s/kg" in r.stdout and "6.5754 Hz" in r.stdout
    if name == "teaching_in.py":
        assert "protective-stop" in r.stdout


def test_stubs_match_the_whole_package():
    # the compiled module against its .pyi, and every Python module against its own types
    pytest.importorskip("mypy")
    r = subprocess.run([sys.executable, "-m", "mypy.stubtest", "rehab"], capture_output=True, text=True, cwd="/", timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr


def test_plots_from_the_package(tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import rehab
    from rehab.plot import session_overview, stability_chart

    fig, _, chart = stability_chart(gamma=(0.05, 2.0, 40), p=(-1.0, 1.5, 40))
    assert chart["spectral_radius"].shape == (40, 40)
    fig.savefig(tmp_path / "c.png")
    res = rehab.sim.run(None, overrides={"session.duration_s": 0.5})
    fig = session_overview(res)
    fig.savefig(tmp_path / "s.png")
    assert (tmp_path / "s.png").stat().st_size > 10_000
