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


def _scenario_text(scenario):
    """(TOML text, name for messages) of a path, TOML text, dict or None."""
    if scenario is None:
        return default_scenario(), "<embedded default>"
    if isinstance(scenario, dict):
        return _to_toml(scenario), "<dict>"
    if isinstance(scenario, os.PathLike) or (
        isinstance(scenario, str) and "\n" not in scenario and scenario.endswith(".toml")
    ):
        p = pathlib.Path(scenario)
        if not p.exists():
            from .errors import InvalidInputError

            raise InvalidInputError(f"scenario file {p} does not exist")
        return p.read_text(), str(p)
    return str(scenario), "<text>"


def _sets(overrides):
    return [f"{k}={json.dumps(v) if isinstance(v, str) else str(v).lower() if isinstance(v, bool) else v}" for k, v in (overrides or {}).items()]


def summary(scenario=None, *, overrides=None):
    """Run a session without a log and return only its summary dict (what sweeps use)."""
    text, name = _scenario_text(scenario)
    return json.loads(run_session(text, name, _sets(overrides), None))


def run(scenario=None, *, overrides=None, out=None):
    """Run a session.

    ``scenario``: a path, TOML text, a dict, or None for the embedded default (the spastic
    patient on the circle). ``overrides``: {"session.duration_s": 5.0, ...} (dotted paths of
    the scenario, as ``rehab-sim run --set``). ``out``: MCAP path to keep (default: a
    temporary file, removed after reading).
    Returns {"summary": dict, "channels": {topic: {"t_ns", "data"}}, "log": path or None}.
    """
    text, name = _scenario_text(scenario)
    keep = out is not None
    path = str(out) if keep else tempfile.mktemp(suffix=".mcap")
    try:
        summary = json.loads(run_session(text, name, _sets(overrides), path))
        channels = io.read_mcap(path, frames=False)
    finally:
        if not keep and os.path.exists(path):
            os.remove(path)
    return {"summary": summary, "channels": channels, "log": path if keep else None}
