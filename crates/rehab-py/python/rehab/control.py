"""Sampled controllers of rehab-core, stepped from Python or run over a whole signal.

Every class validates its configuration on construction (a bad value raises
:class:`rehab.InvalidInputError` naming the field and the accepted range). ``step`` handles
one sample; ``run`` takes whole recorded signals as arrays (one row per sample) and releases
the GIL; the two give the same numbers.
Controllers with a large configuration (``ThesisHybrid``, ``Supervisor``, ``Trigger``,
``SingularityRobust``, ``SlidingImpedance``) start from the Rust preset and take any of its
fields as keyword arguments; ``default_config()`` lists them, and :func:`from_dict` builds a
controller from a dict. Units are SI, angles in radians, frames are the base frame unless a
name says otherwise (``wrench_in_sensor``).

Model-based controllers use the UR5 with its tooling (``rehab.Robot.ur5()``: the F/T sensor and the
orthosis beyond the flange as payload) unless a ``robot=rehab.Robot`` is given;
``rehab.Robot.ur5(bare=True)`` is the arm alone.
"""
from ._rehab import (
    Admittance,
    ForceLaw,
    Impedance,
    JointId,
    KovacsStepan,
    KovacsStepan6,
    LowPass,
    Moughamir,
    Pid,
    RaibertCraig,
    SingularityRobust,
    SingularityRobustRate,
    SlidingImpedance,
    StabilityGuard,
    Supervisor,
    TaskId,
    ThesisHybrid,
    Trigger,
    WedelSaridis,
)

__all__ = [
    "Admittance",
    "ForceLaw",
    "Impedance",
    "JointId",
    "KovacsStepan",
    "KovacsStepan6",
    "LowPass",
    "Moughamir",
    "Pid",
    "RaibertCraig",
    "SingularityRobust",
    "SingularityRobustRate",
    "SlidingImpedance",
    "StabilityGuard",
    "Supervisor",
    "TaskId",
    "ThesisHybrid",
    "Trigger",
    "WedelSaridis",
    "from_dict",
]


def from_dict(cls, config, **extra):
    """Build ``cls`` from a configuration dict (e.g. one loaded from JSON or TOML).

    ``from_dict(Supervisor, {"dt_s": 0.002, "torque_limit_nm": [...]})`` is
    ``Supervisor(dt_s=0.002, torque_limit_nm=[...])``; ``extra`` keywords win over the dict.
    """
    return cls(**{**dict(config), **extra})
