"""rehab: digital force control for robot-assisted upper-limb rehabilitation.

Thin bindings over the Rust crates rehab-core and rehab-sim:
- ``rehab.analysis``: the Kovács–Stépán teaching-in loop and stability charts;
- ``rehab.Robot``: UR5 kinematics and dynamics from URDF;
- ``rehab.sim``: headless therapy sessions on the Rapier UR5;
- ``rehab.io``: MCAP session logs as numpy arrays.
Units are SI, angles in radians.
"""
from . import analysis, control, io, sim
from ._rehab import Robot
from .errors import InvalidInputError, NumericalError, RehabError, SimulationError

__all__ = ["analysis", "control", "io", "sim", "Robot", "RehabError", "InvalidInputError", "NumericalError", "SimulationError"]
