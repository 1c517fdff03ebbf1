"""MuJoCo's `mj_step` on the same UR5 (`urdf/ur5.urdf`, with the F/T sensor and the orthosis
fused rigidly onto wrist 3 as MuJoCo welds a sensor), Euler at 1 ms: the reference for
`cargo bench --bench session`'s `rapier_only_10s/model_plant_step` (issue #14). Run it in
the same session as the criterion bench:

    pip install mujoco && python3 benches/mujoco_step.py

It prints µs per step (median of 7 runs of 10 000 steps) for the bare arm and the arm with
the fused tooling, under constant gravity-compensating joint torques.
"""
import pathlib
import statistics
import time

import mujoco
import numpy as np

URDF = pathlib.Path(__file__).resolve().parents[1] / "urdf" / "ur5.urdf"
Q0 = np.array([1.2, -1.6, 1.6, 0.0, 1.57, 0.0])


def per_step_us(xml: str, steps: int = 10_000, runs: int = 7) -> float:
    m = mujoco.MjModel.from_xml_string(xml)
    m.opt.timestep = 1e-3
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    d = mujoco.MjData(m)
    times = []
    for _ in range(runs):
        mujoco.mj_resetData(m, d)
        d.qpos[:6] = Q0
        mujoco.mj_forward(m, d)
        d.qfrc_applied[:] = d.qfrc_bias  # gravity compensation at q0
        t = time.perf_counter()
        mujoco.mj_step(m, d, nstep=steps)  # one call: no Python overhead per step
        times.append((time.perf_counter() - t) / steps * 1e6)
    return statistics.median(times)


def main() -> None:
    text = URDF.read_text()
    # MuJoCo reads URDF directly; fixed joints (tool0, ft_sensor, orthosis) are fused by default
    print(f"MuJoCo {mujoco.__version__}, UR5 with the tooling fused, Euler 1 ms: "
          f"{per_step_us(text):.2f} µs per mj_step")


if __name__ == "__main__":
    main()
