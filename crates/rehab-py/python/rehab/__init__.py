"""rehab: digital force control for robot-assisted upper-limb rehabilitation.

Thin bindings over the Rust crates rehab-core and rehab-sim:
- ``rehab.analysis``: the Kovács–Stépán teaching-in loop, the general sampled loop, stability
  charts and the robust certificate;
- ``rehab.Robot``: UR5 kinematics and dynamics from URDF (single and batch calls);
- ``rehab.control``: every controller of rehab-core, ``step`` and batch ``run``;
- ``rehab.sim``: headless therapy sessions on the Rapier UR5;
- ``rehab.io``: MCAP session logs as numpy arrays (or pandas DataFrames);
- ``rehab.plot``: the stability chart and a session overview (``pip install 'rehab[plot]'``);
- ``rehab.sweep``: parameter sweeps over any ``concurrent.futures.Executor`` (processes,
  Dask, Ray).
Units are SI, angles in radians.
"""
from . import analysis, control, io, plot, sim, sweeps
from ._rehab import Robot, __version__
from .errors import (
    InvalidInputError,
    NumericalError,
    RehabError,
    SimulationError,
    UnreachableError,
)
from .sweeps import RayExecutor, grid, sweep, to_frame

__all__ = [
    "__version__",
    "analysis",
    "control",
    "io",
    "plot",
    "sim",
    "sweeps",
    "sweep",
    "grid",
    "to_frame",
    "RayExecutor",
    "Robot",
    "RehabError",
    "InvalidInputError",
    "NumericalError",
    "UnreachableError",
    "SimulationError",
]
