"""Headless therapy sessions on the Rapier UR5."""
import json
import os
import pathlib
import tempfile

from . import io
from ._rehab import default_scenario, run_session


def _to_toml(d, prefix=""):
    lines = []
    tables = []
    for k, v in d.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, str):
            lines.append(f'{k} = "{v}"')
        elif isinstance(v, bool):
            lines.append(f"{k} = {'true' if v else 'false'}")
        else:
            lines.append(f"{k} = {v!r}".replace("(", "[").replace(")", "]"))
    out = "\n".join(lines) + "\n"
    for k, v in tables:
        name = f"{prefix}{k}"
        out += f"[{name}]\n" + _to_toml(v, prefix=name + ".")
    return out


def run(scenario=None, *, overrides=None, out=None):
    """Run a session.

    ``scenario``: a path, TOML text, a dict, or None for the embedded default (the spastic
    patient on the circle). ``overrides``: {"session.duration_s": 5.0, ...}. ``out``: MCAP
    path to keep (default: a temporary file, removed after reading).
    Returns {"summary": dict, "channels": {topic: arrays}, "log": path or None}.
    """
    if scenario is None:
        text, name = default_scenario(), "<embedded default>"
    elif isinstance(scenario, dict):
        text, name = _to_toml(scenario), "<dict>"
    elif isinstance(scenario, (str, os.PathLike)) and pathlib.Path(str(scenario)).suffix == ".toml" and pathlib.Path(str(scenario)).exists():
        text, name = pathlib.Path(scenario).read_text(), str(scenario)
    else:
        text, name = str(scenario), "<text>"
    sets = [f"{k}={json.dumps(v) if isinstance(v, str) else v}" for k, v in (overrides or {}).items()]
    keep = out is not None
    path = str(out) if keep else tempfile.mktemp(suffix=".mcap")
    try:
        summary = json.loads(run_session(text, name, sets, path))
        channels = io.read_mcap(path)
    finally:
        if not keep and os.path.exists(path):
            os.remove(path)
    return {"summary": summary, "channels": channels, "log": path if keep else None}
