"""Kovács & Stépán (2002) Fig. 7: the stability chart of the sampled teaching-in loop.

The stable domain in the (γ, p) plane (γ = ω_n τ, p = k_p s2 / ω_n, eq. (22)) for one sample
of delay, shaded by the spectral radius, with the boundary (ρ = 1). On top: the analytic
boundaries of eqs. (26)–(27) (a0 = 0 flip, a1 = 0 Neimark–Sacker, a2 = 0 fold), the case
study's operating line γ = 0.6 (eqs. (37)–(41)) with k_p = 0.01 s/kg and the critical gain,
and the deadbeat point γ = π/3, p = −1/√3 (eq. (36)).

    python examples/stability_chart.py [OUT_DIR]

Writes ``stability_chart.png`` and prints the case-study numbers.
"""
import os
import sys

import matplotlib

matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import rehab  # noqa: E402
from rehab.plot import stability_chart  # noqa: E402

out_dir = sys.argv[1] if len(sys.argv) > 1 else "."
os.makedirs(out_dir, exist_ok=True)  # the README writes out/, which a fresh clone lacks
n = 120 if os.environ.get("REHAB_QUICK") else 400

fig, ax, chart = stability_chart(gamma=(0.01, 2.3, n), p=(-1.5, 2.0, n), contours=(0.2, 0.4, 0.6, 0.8))

# The analytic boundaries of eq. (27), drawn over the computed chart so the two can be
# compared by eye: a2 > 0 ⇔ p > (−3 + 3 cos γ)/ sin γ, a1 > 0 ⇔ p < 1/tan γ,
# a0 > 0 ⇔ p > −(1 + cos γ)/ sin γ.
g = np.linspace(0.02, 2.3, 400)
ax.plot(g, (-3 + 3 * np.cos(g)) / np.sin(g), "b--", lw=1, label="a2 = 0: fold (eq. 27)")
ax.plot(g, 1 / np.tan(g), "m--", lw=1, label="a1 = 0: Neimark–Sacker (eq. 27)")
ax.plot(g, -(1 + np.cos(g)) / np.sin(g), "g--", lw=1, label="a0 = 0: flip (eq. 27)")
ti = rehab.analysis.TeachingIn(m2=3.0, s2=1200.0, tau=0.03)
p_line = np.linspace(-1.5, 2.0, 50)
ax.plot(np.full_like(p_line, ti.gamma), p_line, "r:", lw=1, label=f"case study γ = {ti.gamma:.2f}")
p_op, p_crit = ti.p(0.01), ti.p(ti.critical_gain)
ax.plot([ti.gamma], [p_op], "ro", label=f"k_p = 0.01 s/kg (ratio {ti.force_error_ratio(0.01):.2f})")
ax.plot([ti.gamma], [p_crit], "r^", label=f"k_p,crit = {ti.critical_gain:.4f} s/kg, f_NS = {ti.ns_frequency_hz:.3f} Hz")
ax.plot([np.pi / 3], [-1 / np.sqrt(3)], "k*", ms=10, label="deadbeat (π/3, −1/√3)")
ax.set_ylim(-1.5, 2.0)
# the legend below the axes: over the chart it would hide the NS boundary
fig.set_size_inches(7.5, 7.0)
ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, frameon=False)
fig.tight_layout()
path = os.path.join(out_dir, "stability_chart.png")
fig.savefig(path, dpi=130)
plt.close(fig)

# the chart's boundary on the case-study line equals the analytic critical gain
col = np.argmin(abs(chart["x"] - ti.gamma))
stable_p = chart["y"][chart["stable"][:, col]]
print(f"gamma = {ti.gamma:.4f}, stiffness limit = {ti.stiffness_limit:.1f} N/m")
print(f"kp_crit = {ti.critical_gain:.6f} s/kg (p = {p_crit:.4f}); chart's stable p on this line: "
      f"{stable_p.min():.3f} .. {stable_p.max():.3f}")
print(f"NS frequency at the limit = {ti.ns_frequency_hz:.4f} Hz")
print(f"wrote {path}")
