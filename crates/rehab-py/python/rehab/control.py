"""Sampled controllers of rehab-core, stepped from Python or run over a whole signal."""
from ._rehab import ForceLaw, KovacsStepan, Moughamir, Pid

__all__ = ["Pid", "KovacsStepan", "ForceLaw", "Moughamir"]
