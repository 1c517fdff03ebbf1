"""Overhead of calling rehab's controllers from Python (issue: rehab for Python).

    cargo bench --bench controllers     # the Rust figures (controller_step, controller_batch)
    python benches/python_overhead.py   # the Python figures, and the ratio to Rust if found

Per-step cost of ``step`` from Python (timeit, best of 5) and the per-sample cost of a batch
``run`` over 10⁶ samples (PID) and 10⁴ samples (UR5 joint inverse dynamics), compared with
criterion's estimate of the same loop in Rust (``target/criterion/controller_batch``).
"""
import json
import pathlib
import timeit

import numpy as np

import rehab

ROOT = pathlib.Path(__file__).resolve().parent.parent


def best(stmt, number, **ns):
    return min(timeit.repeat(stmt, number=number, repeat=5, globals=ns)) / number


def rust_ns(group, name):
    p = ROOT / "target" / "criterion" / group / name / "new" / "estimates.json"
    if not p.exists():
        return None
    return json.loads(p.read_text())["median"]["point_estimate"]


pid = rehab.control.Pid(kp=12.0, ki=6.0, kd=6.0, tf_s=0.05, dt_s=0.002)
ks = rehab.control.KovacsStepan(kp_s_per_kg=0.01)
trig = rehab.control.Trigger(dt_s=0.002)
q = np.array([1.21, -1.63, 1.58, 0.03, 1.57, 0.02])
z = np.zeros(6)
jid = rehab.control.JointId(omega_rad_per_s=[20.0] * 6)
hyb = rehab.control.ThesisHybrid(dt_s=0.002)
f3 = np.array([0.0, 0.0, 1.0])

print("step from Python (per call):")
for label, stmt, ns in [
    ("Pid.step", "pid.step(0.3)", {"pid": pid}),
    ("KovacsStepan.step", "ks.step(3.0, 0.1)", {"ks": ks}),
    ("Trigger.step", "t.step(0.6)", {"t": trig}),
    ("JointId.step (UR5, numpy in/out)", "c.step(q, z, q, z, z)", {"c": jid, "q": q, "z": z}),
    ("ThesisHybrid.step (UR5, dict out)", "c.step(q, z, f)", {"c": hyb, "q": q, "z": z, "f": f3}),
]:
    print(f"  {label:36s} {best(stmt, 20000, **ns) * 1e9:8.0f} ns")

print("batch run (per sample):")
e = np.sin(np.arange(1_000_000) * 1e-3)
t_py = best("rehab.control.Pid(kp=12.0, ki=6.0, kd=6.0, tf_s=0.05, dt_s=0.002).run(e)", 1, rehab=rehab, e=e)
rs = rust_ns("controller_batch", "pid_1e6")
ratio = f"  Rust {rs / 1e6:.2f} ns/sample, Python/Rust = {t_py / (rs * 1e-9):.3f}" if rs else "  (run cargo bench --bench controllers for the Rust figure)"
print(f"  Pid.run over 1e6 samples: {t_py / 1e6 * 1e9:.2f} ns/sample{ratio}")
k = 10_000
qs = q + 1e-4 * np.arange(k)[:, None]
zs = np.zeros((k, 6))
q0 = np.tile(q, (k, 1))
t_py = best("rehab.control.JointId(omega_rad_per_s=[20.0] * 6).run(qs, zs, q0, zs, zs)", 1, rehab=rehab, qs=qs, zs=zs, q0=q0)
rs = rust_ns("controller_batch", "joint_id_1e4")
ratio = f"  Rust {rs / k:.0f} ns/sample, Python/Rust = {t_py / (rs * 1e-9):.3f}" if rs else ""
print(f"  JointId.run over 1e4 samples: {t_py / k * 1e9:.0f} ns/sample{ratio}")

# the 10⁶-cell closed-form chart from Python (issue #14: numpy's closed form took 10.5 ms on one
# core), against criterion's Rust figure for the same chart (`cargo bench --bench analysis`)
t_py = best('rehab.analysis.chart(("gamma", 0.05, 2.2, 1000), ("p", -2.0, 3.0, 1000))', 5, rehab=rehab)
rs = rust_ns("chart_1000x1000", "closed_form")
ratio = f"  Rust {rs / 1e6:.2f} ms, Python/Rust = {t_py / (rs * 1e-9):.2f}" if rs else ""
print(f"rehab.analysis.chart 1000×1000 (closed form): {t_py * 1e3:.2f} ms{ratio}")
