"""Headless therapy sessions on the Rapier UR5."""
import json
import os
import pathlib
import tempfile

from . import io
from ._rehab import default_scenario, run_session, summary_fields

__all__ = ["run", "summary", "fields"]


def _scenario(scenario):
    """(TOML text or dict, name for messages) of a path, TOML text, dict or None. A dict is
    read by serde as the typed scenario (numpy scalars and arrays are accepted). A string that
    names an existing file is a path, whatever its suffix; a path-like, or a one-line string
    ending in ``.toml`` (any case), that names no file raises :class:`FileNotFoundError`."""
    if scenario is None:
        return default_scenario(), "<embedded default>"
    if isinstance(scenario, dict):
        return scenario, "<dict>"
    one_line = isinstance(scenario, str) and "\n" not in scenario
    if isinstance(scenario, os.PathLike) or (one_line and os.path.isfile(scenario)):
        p = pathlib.Path(scenario)
        if not p.is_file():
            raise FileNotFoundError(2, "No such scenario file", str(p))
        return p.read_text(), str(p)
    if one_line and scenario.strip().lower().endswith(".toml"):
        raise FileNotFoundError(2, "No such scenario file", scenario)
    if not isinstance(scenario, str):
        raise TypeError(f"`scenario`: a path, TOML text, a dict or None, got {type(scenario).__name__}")
    return scenario, "<text>"


def fields(kind=None):
    """The summary's fields: a list of dicts ``name`` (the key; nested ones dotted, such as
    ``robot.packages``), ``kind`` (the ``controller.kind`` whose section it is; None: every
    session has it), ``json_type`` (``"number | null"`` where it can be None) and
    ``description`` (what it is, its unit in brackets, when it is None). ``kind="..."``: the
    common fields and that kind's only. The same list as ``rehab-sim fields`` and
    ``docs/summary.md``, from the summary's doc comments."""
    out = json.loads(summary_fields())
    if kind is not None:
        kinds = {f["kind"] for f in out if f["kind"]}
        if kind not in kinds:
            from .errors import InvalidInputError

            raise InvalidInputError(f"kind = {kind!r}: expected one of {', '.join(sorted(kinds))}")
        out = [f for f in out if f["kind"] in (None, kind)]
    return out


def summary(scenario=None, *, overrides=None):
    """Run a session without a log and return only its summary dict (what sweeps use)."""
    source, name = _scenario(scenario)
    return json.loads(run_session(source, name, dict(overrides or {}), None))


def run(scenario=None, *, overrides=None, out=None, frames=None):
    """Run a session.

    ``scenario``: a path, TOML text, a dict, or None for the embedded default (the spastic
    patient on the circle). ``overrides``: {"session.duration_s": 5.0, ...} (dotted paths of
    the scenario, as ``rehab-sim run --set``). ``out``: MCAP path to keep (default: a file
    in a temporary folder, removed after reading). Ctrl-C stops the session cleanly
    (``KeyboardInterrupt``; a kept log is finished and readable).
    Returns {"summary": dict, "channels": ..., "log": path or None}, the channels exactly
    what :func:`rehab.io.read_mcap` returns for the log with the same ``frames`` (None, the
    default: pandas DataFrames when pandas is installed; False: {topic: {"t_ns", "data"}}).
    """
    source, name = _scenario(scenario)
    if out is not None:
        summary = json.loads(run_session(source, name, dict(overrides or {}), str(out)))
        return {"summary": summary, "channels": io.read_mcap(str(out), frames=frames), "log": str(out)}
    with tempfile.TemporaryDirectory(prefix="rehab-session-") as d:
        path = os.path.join(d, "session.mcap")
        summary = json.loads(run_session(source, name, dict(overrides or {}), path))
        channels = io.read_mcap(path, frames=frames)
    return {"summary": summary, "channels": channels, "log": None}
