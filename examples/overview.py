"""The README's picture: a stability chart and a session, side by side.

Left: the teaching-in loop of Kovács & Stépán (2002) over the sampling time τ and the gain kp
(m2 = 3 kg, s2 = 1200 N/m), the two shipped teaching-in scenarios' gains marked. Right: the
two sessions on the simulated UR5, the sensed force: at 0.41·kp_crit it settles; past kp_crit
it vibrates until the supervisor stops the arm.

    python examples/overview.py [OUT_DIR]

Writes ``overview.png`` (the README's is ``docs/overview.png``).
"""
import os
import pathlib
import sys

import matplotlib

matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))
import matplotlib.pyplot as plt  # noqa: E402

import rehab  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
out_dir = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
out_dir.mkdir(parents=True, exist_ok=True)
n = 80 if os.environ.get("REHAB_QUICK") else 240

loop = rehab.analysis.TeachingIn(m2=3.0, s2=1200.0, tau=0.03)
sessions = [("teaching_in_stable.toml", 0.01, "C0"), ("teaching_in_oscillating.toml", 0.0263, "C3")]
with plt.rc_context(rehab.plot.STYLE):
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.6), width_ratios=[1.1, 1])
    rehab.plot.stability_chart(("tau", 0.005, 0.05, n), ("kp", 0.001, 0.05, n), m2=3.0, s2=1200.0, ax=left,
                               title="Where the sampled teaching-in loop is stable")
    for name, kp, color in sessions:
        left.plot([0.03], [kp], "o", color=color, ms=8, mec="w")
    for name, kp, color in sessions:
        # each as shipped (the stable one's 1.6 s), the vibrating one for 3 s
        over = {"session.duration_s": 3.0} if "oscillating" in name else None
        r = rehab.sim.run(str(ROOT / "scenarios" / name), overrides=over, frames=False)
        st = r["channels"]["/controller/state"]
        force = st["data"][:, rehab.io.CONTROLLER_STATE_COLUMNS.index("patient_force")]
        s = r["summary"]
        stop = f", stopped at {s['stopped_at_s']:.2f} s" if s["stopped_at_s"] is not None else ""
        right.plot(st["t_ns"] * 1e-9, force, color=color, lw=1.0,
                   label=f"kp = {kp} s/kg ({kp / loop.critical_gain:.2f} kp_crit){stop}")
        print(f"{name}: {s['safety_state']}{stop}")
    right.set(xlabel="t [s]", ylabel="sensed axial force [N]",
              title="The same loop on the simulated UR5 (τ = 30 ms)")
    right.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(out_dir / "overview.png", dpi=80)
print(f"wrote {out_dir / 'overview.png'}")
