"""The documentation runs (issue #28): the README's Python example as it is, the tutorial
notebook executed, the API reference built with warnings as errors, and every relative link of
the README and of docs/ pointing at a file that exists."""
import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", ROOT / "ARCHITECTURE.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_the_readme_python_example_runs_as_it_is(tmp_path):
    pytest.importorskip("matplotlib")
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    (tmp_path / "scenarios").symlink_to(ROOT / "scenarios")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    r = subprocess.run([sys.executable, "-c", block], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    assert "kp_crit = 0.02436 s/kg" in r.stdout and "(Kovács & Stépán eq. 7" in r.stdout
    assert (tmp_path / "stable.png").stat().st_size > 10_000 and (tmp_path / "stable.mcap").exists()


def test_the_tutorial_notebook_executes(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("REHAB_SCENARIOS", str(ROOT / "scenarios"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(ROOT / "docs" / "tutorial.ipynb", as_version=4)
    assert not any(c.get("outputs") for c in nb.cells if c.cell_type == "code"), "commit it without outputs"
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "kp_crit = 0.02436 s/kg" in text and "against 0.6000 (eq. 7)" in text
    for png in ["chart.png", "vibrating.png"]:
        assert (tmp_path / png).stat().st_size > 10_000


def test_the_api_reference_builds_with_warnings_as_errors(tmp_path):
    pytest.importorskip("pdoc")
    import rehab

    out = tmp_path / "api"
    r = subprocess.run([sys.executable, "-W", "error", "-m", "pdoc", "rehab", "-o", str(out)],
                       capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert r.returncode == 0 and "Warn" not in r.stderr, r.stderr
    html = {p.stem: p.read_text() for p in (out / "rehab").glob("*.html")}
    html["rehab"] = (out / "rehab.html").read_text()
    for module in ["analysis", "control", "io", "plot", "sim", "sweeps"]:
        for name in getattr(rehab, module).__all__:
            assert f'id="{name}"' in html[module], (module, name)
    for name in ["Robot", "sweep", "RehabError"]:
        assert f'id="{name}"' in html["rehab"], name


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_relative_link_resolves(page):
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", page.read_text()):
        if "://" in target:
            continue
        assert (page.parent / target).exists(), f"{page.name}: {target}"
