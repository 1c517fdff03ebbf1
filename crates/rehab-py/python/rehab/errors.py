"""The exception tree of rehab: everything under RehabError."""


class RehabError(Exception):
    """Base class of every error raised by rehab."""


class InvalidInputError(RehabError, ValueError):
    """An input or configuration value out of range, of the wrong shape, or not finite.
    The message names the field and the accepted range."""


class NumericalError(RehabError, ArithmeticError):
    """A numerical failure (singular configuration, unreachable pose, failed factorisation)."""


class UnreachableError(NumericalError):
    """A target the mechanism cannot reach: no joint vector reproduces the pose within 1e-9."""


class SimulationError(RehabError, RuntimeError):
    """A session that could not run or could not write its log."""
