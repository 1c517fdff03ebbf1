"""Shared fixtures: the rehab-sim binary (built by scripts/test-all.sh) and a session log."""
import json
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def sim_bin() -> pathlib.Path:
    p = pathlib.Path(os.environ.get("REHAB_SIM_BIN", ROOT / "target" / "release" / "rehab-sim"))
    if not p.exists():
        subprocess.run(["cargo", "build", "--release", "-p", "rehab-sim"], cwd=ROOT, check=True)
    return p


@pytest.fixture(scope="session")
def session_log(sim_bin, tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("log") / "session.mcap"
    summary = out.with_suffix(".json")
    subprocess.run(
        [str(sim_bin), "run", "-q", "--set", "session.duration_s=3.0", "--out", str(out), "--summary-json", str(summary)],
        check=True,
    )
    return {"path": out, "summary": json.loads(summary.read_text()), "duration_s": 3.0, "dt_s": 0.001, "tau_s": 0.002}
