"""Session logs."""
from ._rehab import read_mcap as _read_mcap


def read_mcap(path):
    """Read an MCAP session log into {topic: arrays}.

    Each value is a dict with ``t_ns`` (simulated time [ns]) and ``data`` (one row per
    message: joint states give 18 columns — q [rad], q̇ [rad/s], τ [N·m]; wrenches give 6 —
    force [N], torque [N·m]). With pandas installed, use ``to_frames``.
    """
    raw = _read_mcap(str(path))
    return {topic: {"t_ns": t, "data": d} for topic, (t, d) in raw.items()}


def to_frames(logs):
    """The same as pandas DataFrames indexed by time [s] (needs pandas)."""
    import pandas as pd

    return {topic: pd.DataFrame(v["data"], index=v["t_ns"] * 1e-9) for topic, v in logs.items()}
