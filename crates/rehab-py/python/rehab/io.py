"""Session logs."""
import warnings

import numpy as np

from ._rehab import read_mcap as _read_mcap

__all__ = ["read_mcap", "to_frames", "to_arrays", "columns", "TruncatedLogWarning", "CONTROLLER_STATE_COLUMNS", "JOINT_NAMES", "ARM_JOINT_NAMES", "WRENCH_COLUMNS", "LINK_COLUMNS", "HAND_COLUMNS", "ARM_POINT_COLUMNS", "MODE_NAMES", "SAFETY_NAMES"]


class TruncatedLogWarning(UserWarning):
    """A log cut short (a killed session), read up to its last complete chunk."""

#: Columns of ``/controller/state`` rows (units: N for forces, m for errors, rad, m/s, 1).
CONTROLLER_STATE_COLUMNS = (
    "mode",
    "safety_state",
    "triggered",
    "force_reference",
    "patient_force",
    "control_force",
    "total_force",
    "radial_error",
    "plane_error",
    "phase",
    "tangential_speed",
    "alpha",
    "stability_margin",
)
#: The UR5's joints, in ``/joint_states`` order.
JOINT_NAMES = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
#: The articulated arm's joints (``/patient/arm``).
ARM_JOINT_NAMES = ("shoulder_flexion", "elbow_flexion")
#: Columns of a wrench row: force [N], torque [N·m].
WRENCH_COLUMNS = ("force.x", "force.y", "force.z", "torque.x", "torque.y", "torque.z")
#: Columns of ``/ur/link`` rows (s, s, periods, s, counter, echo).
LINK_COLUMNS = ("robot_time", "host_time", "round_trip", "compute_time", "counter", "echo")
#: Columns of ``/patient/markers`` for a force patient: the hand's centre [m, base_link].
HAND_COLUMNS = ("hand.x", "hand.y", "hand.z")
#: And for the articulated arm: its shoulder, elbow and wrist centres [m, base_link].
ARM_POINT_COLUMNS = tuple(f"{j}.{c}" for j in ("shoulder", "elbow", "wrist") for c in "xyz")

#: Mode codes of the ``mode`` column (−1: unknown).
MODE_NAMES = ("passive", "active-assisted", "resistive", "error-amplification", "counterbalance")
#: Safety-state codes of the ``safety_state`` column (−1: unknown).
SAFETY_NAMES = ("normal", "protective-stop", "braked", "hold", "passive")


def read_mcap(path, *, frames=None):
    """Read an MCAP session log into {topic: arrays}.

    As DataFrames (indexed by time [s]), the columns are named: ``position.<joint>``,
    ``velocity.<joint>``, ``effort.<joint>`` for joint states [rad, rad/s, N·m];
    ``force.x`` … ``torque.z`` for wrenches [N, N·m]; :data:`CONTROLLER_STATE_COLUMNS` for
    ``/controller/state``, its ``mode`` and ``safety_state`` categorical and ``triggered``
    a bool; :data:`LINK_COLUMNS` for ``/ur/link``; :data:`HAND_COLUMNS` or
    :data:`ARM_POINT_COLUMNS` for ``/patient/markers``. ``/safety/events`` is decoded: kind,
    reason, value, limit, index, from_state, to_state, stopping_time_s, stopping_distance_m.
    As dicts (``frames=False``) each topic has ``t_ns`` (log time [ns]), ``data`` (one float
    row per message) and ``columns`` (their names, None for topics with times only: tf, path);
    ``/safety/events`` has the decoded fields as lists and arrays.

    A missing file raises :class:`FileNotFoundError`; a log cut short (a killed session) is
    read up to its last complete chunk with a :class:`TruncatedLogWarning` saying where it
    ended.

    ``frames``: None (default) gives pandas DataFrames (indexed by time [s]) when pandas is
    installed and the dicts otherwise; True or False forces one or the other.
    """
    raw, truncated, events = _read_mcap(str(path))
    if truncated is not None:
        # a log cut short (a killed session) is read up to its last complete chunk
        warnings.warn(truncated, TruncatedLogWarning, stacklevel=2)
    logs = {topic: {"t_ns": t, "data": d, "columns": columns(topic, d.shape[1] if d.ndim == 2 else 0)}
            for topic, (t, d) in raw.items()}
    if "/safety/events" in logs:
        # decoded: kind, reason, value, limit, index, states, and an at-rest event's stop
        logs["/safety/events"] = {k: (list(v) if isinstance(v, list) else v) for k, v in events.items()}
    if frames is None:
        try:
            import pandas  # type: ignore[import-untyped]  # noqa: F401
        except ImportError:
            frames = False
        else:
            frames = True
    return to_frames(logs) if frames else logs


def columns(topic, n):
    """The names of a topic's ``data`` columns (``position.<joint>``, ``force.x``, …); None
    for a topic with times only or a row of another width."""
    joints = {"/joint_states": JOINT_NAMES, "/patient/arm": ARM_JOINT_NAMES}
    if topic in joints:
        names = tuple(f"{kind}.{j}" for kind in ("position", "velocity", "effort") for j in joints[topic])
    elif topic == "/controller/joint_command":
        names = tuple(f"effort.{j}" for j in JOINT_NAMES)
    elif topic in ("/ft_sensor/wrench", "/patient/wrench"):
        names = WRENCH_COLUMNS
    elif topic == "/controller/state":
        names = CONTROLLER_STATE_COLUMNS
    elif topic == "/ur/link":
        names = LINK_COLUMNS
    elif topic == "/patient/markers":
        names = HAND_COLUMNS if n == 3 else ARM_POINT_COLUMNS
    else:
        return None
    return names if len(names) == n else None


def to_frames(logs):
    """The same as pandas DataFrames indexed by time [s] (needs pandas)."""
    import pandas as pd

    out = {}
    for topic, v in logs.items():
        index = pd.Index(v["t_ns"] * 1e-9, name="t_s")
        if topic == "/safety/events":
            ev = {k: x for k, x in v.items() if k != "t_ns"}
            df = pd.DataFrame(ev, index=index)
            for c in ("kind", "from_state", "to_state"):
                df[c] = df[c].astype("category")
            out[topic] = df
            continue
        data = v["data"]
        if data.ndim < 2 or data.shape[1] == 0:
            # topics with times only (tf, path): an empty frame on the time index
            out[topic] = pd.DataFrame(index=index)
            continue
        cols = v.get("columns") or columns(topic, data.shape[1])
        df = pd.DataFrame(data, index=index, columns=list(cols) if cols else None)
        if topic == "/controller/state":
            # codes back to their names (−1: unknown), the flag to a bool
            for c, names in (("mode", MODE_NAMES), ("safety_state", SAFETY_NAMES)):
                codes = df[c].to_numpy().astype(int)
                df[c] = pd.Categorical.from_codes(np.where(codes < len(names), codes, -1), categories=list(names))
            df["triggered"] = df["triggered"].astype(bool)
        elif topic == "/ur/link":
            for c in ("counter", "echo"):
                df[c] = df[c].astype(np.int32)
        out[topic] = df
    return out


def to_arrays(frames):
    """:func:`read_mcap`'s DataFrames back to its arrays ({topic: {"t_ns", "data"}}, the
    categories as their codes, the flags as 0/1)."""
    out = {}
    for topic, df in frames.items():
        t = np.asarray(df.index, dtype=float) * 1e9
        if topic == "/safety/events":
            out[topic] = {"t_ns": t, **{c: (df[c].astype(str).tolist() if df[c].dtype.name == "category" or df[c].dtype == object else df[c].to_numpy()) for c in df.columns}}
            continue
        cols = []
        for c in df.columns:
            col = df[c]
            cols.append(col.cat.codes.to_numpy(dtype=float) if col.dtype.name == "category" else col.to_numpy(dtype=float))
        data = np.column_stack(cols) if cols else np.zeros((len(df), 0))
        out[topic] = {"t_ns": t, "data": data}
    return out
