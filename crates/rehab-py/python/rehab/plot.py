"""Plots (needs the optional extra ``rehab[plot]``, i.e. matplotlib).

- :func:`stability_chart`: the stable region of any chart :func:`rehab.analysis.chart` makes
  (the teaching-in loop over (γ, p) by default, in the style of Kovács & Stépán (2002) Fig. 7;
  τ × kp, s2 × kp, ...), shaded by the spectral radius, its contours labelled, the boundary
  (spectral radius 1) the thick line.
- :func:`session_overview`: a session's path, forces, kind-specific error or speed, trigger,
  mode and safety state over time; only the panels and lines the session has.

Sizes are for reading: tick labels 9 pt, labels and legends 9–10 pt.
"""
import contextlib

import numpy as np

__all__ = ["stability_chart", "session_overview", "AXIS_LABELS", "STYLE"]

#: Axis labels of the chart parameters (``rehab.analysis.chart``'s names).
AXIS_LABELS = {
    "gamma": r"$\gamma = \omega_n \tau$",
    "p": r"$p = k_p s / \omega_n$",
    "tau": r"sampling time $\tau$ [s]",
    "kp": r"gain $k_p$ [s/kg]",
    "s2": r"relaxer stiffness $s_2$ [N/m]",
    "m2": r"handle mass $m_2$ [kg]",
    "delay": "delay d [samples]",
}

#: Readable sizes for every figure of this module.
STYLE = {
    "font.size": 10,
    "axes.titlesize": 10,
    "axes.labelsize": 10,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "legend.fontsize": 9,
}


def _plt():
    try:
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("rehab.plot needs matplotlib: pip install 'rehab[plot]'") from e
    return plt


def _style(plt):
    return plt.rc_context(STYLE) if plt is not None else contextlib.nullcontext()


def stability_chart(
    x=("gamma", 0.01, 2.2, 300),
    y=("p", -1.2, 1.2, 300),
    *,
    chart=None,
    ax=None,
    contours=(0.2, 0.4, 0.6, 0.8),
    title=None,
    gamma=None,
    p=None,
    **chart_options,
):
    """Draw a stability chart and return ``(fig, ax, chart)``.

    ``x`` and ``y`` are :func:`rehab.analysis.chart`'s axes, ``(name, start, stop, n)``, over
    any two of γ, p, τ, kp, s2, m2 and the delay; ``chart_options`` are its keywords (``m2``,
    ``s2``, ``tau``, ``kp``, ``delay``, ``method``). Or pass ``chart=``, a dict that
    ``rehab.analysis.chart`` returned, to draw it as it is. The stable region (spectral radius
    < 1) is shaded by the radius, its contours at ``contours`` are labelled, and the boundary
    (radius 1) is the thick line, as in Kovács & Stépán's Fig. 7. ``gamma=(lo, hi, n)`` and
    ``p=(lo, hi, n)`` are the (γ, p) chart's short form.
    """
    from . import analysis

    plt = _plt()
    if gamma is not None:
        x = ("gamma", *gamma)
    if p is not None:
        y = ("p", *p)
    c = chart if chart is not None else analysis.chart(x, y, **chart_options)
    xs, ys, rho = c["x"], c["y"], c["spectral_radius"]
    x_name, y_name = c.get("x_name", "x"), c.get("y_name", "y")
    with _style(plt):
        if ax is None:
            fig, ax = plt.subplots(figsize=(7, 5))
        else:
            fig = ax.figure
        shade = np.where(c["stable"], rho, np.nan)
        # the unstable region (radius >= 1, left blank by the mesh) gets its own tint, so it
        # is not mistaken for the stable cells whose radius is close to 1
        ax.set_facecolor("#f3d3d3")
        mesh = ax.pcolormesh(xs, ys, shade, shading="auto", cmap="Greys_r", vmin=0, vmax=1)
        fig.colorbar(mesh, ax=ax, label="spectral radius (stable region)")
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        handles = [Patch(color="#f3d3d3", label="unstable (radius ≥ 1)"),
                   Line2D([], [], color="k", lw=2.0, label="stability boundary (radius 1)")]
        if contours:
            levels = [v for v in contours if np.nanmin(rho) < v < 1.0]
            if levels:
                cs = ax.contour(xs, ys, rho, levels=levels, colors="0.35", linewidths=0.7)
                ax.clabel(cs, fmt=lambda v: f"ρ = {v:g}", fontsize=8, inline=True)
        if np.nanmin(rho) < 1.0 < np.nanmax(rho):
            ax.contour(xs, ys, rho, levels=[1.0], colors="k", linewidths=2.0)
        ax.legend(handles=handles, loc="lower left")
        ax.set_xlabel(AXIS_LABELS.get(x_name, x_name))
        ax.set_ylabel(AXIS_LABELS.get(y_name, y_name))
        ax.set_title(title or f"Stability chart of the sampled teaching-in loop: {x_name} × {y_name}")
    return fig, ax, c


# kinds whose controller state has a trigger; labels of the force columns by kind
_TRIGGERED = {"thesis-hybrid"}
_PATIENT_FORCE = {
    "kovacs-stepan": "sensed axial force",
    "teach-replay": "sensed axial force",
    "isometric": "sensed force along the push",
}


def _finite(v):
    return v is not None and np.isfinite(v).any()


def session_overview(result, *, fig=None, kind=None):
    """Overview of a session from :func:`rehab.sim.run`, or of what :func:`rehab.io.read_mcap`
    returns (also wrapped as ``{"channels": read_mcap(path)}``). Returns the figure.

    The panels follow the session's kind (``kind``, else the summary's, else what the log
    holds): the flange path in the base xz plane (forward kinematics of the logged joint
    positions); the forces the kind has, the reference drawn dashed over the total it tracks;
    the radial or tracking error, or the commanded speed of teaching-in; the triggered
    assistance on the circle only; the mode where it changes, and the safety state. A panel
    with nothing to show, and a line that is all NaN, are left out.
    """
    from . import io
    from ._rehab import Robot

    plt = _plt()
    ch = result["channels"] if "channels" in result else result
    # read_mcap's DataFrames (indexed by t [s]) back to its arrays
    if any(hasattr(v, "to_numpy") for v in ch.values()):
        ch = io.to_arrays(ch)
    if "/joint_states" not in ch:
        from .errors import InvalidInputError

        raise InvalidInputError("session_overview: expected rehab.sim.run's result or read_mcap's channels (no /joint_states)")
    summary = result.get("summary") if isinstance(result, dict) else None
    if kind is None and isinstance(summary, dict):
        kind = summary.get("kind")
    cols = io.CONTROLLER_STATE_COLUMNS
    st = ch.get("/controller/state")
    have_state = st is not None and len(st["data"])
    t = st["t_ns"] * 1e-9 if have_state else None
    col = (lambda name: st["data"][:, cols.index(name)]) if have_state else (lambda name: None)

    panels = ["path"]
    forces = [n for n in ("force_reference", "total_force", "patient_force", "control_force") if _finite(col(n))]
    if forces:
        panels.append("forces")
    error = next((n for n in ("radial_error", "tangential_speed") if _finite(col(n))), None)
    if error:
        panels.append("error")
    triggered = col("triggered")
    if have_state and (kind in _TRIGGERED or (kind is None and np.any(triggered > 0))):
        panels.append("trigger")
    if have_state:
        panels.append("states")

    with _style(plt):
        if fig is None:
            fig = plt.figure(figsize=(11, 3.4 * ((len(panels) + 1) // 2) + 0.6))
        grid = fig.subplots((len(panels) + 1) // 2, 2, squeeze=False).ravel()
        for extra in grid[len(panels):]:
            extra.remove()
        for ax, panel in zip(grid, panels):
            if panel == "path":
                js = ch["/joint_states"]
                if len(js["data"]):
                    poses = Robot.ur5().forward_kinematics_batch(js["data"][:, :6])
                    ax.plot(poses[:, 0, 3], poses[:, 2, 3], lw=1.0)
                ax.set(xlabel="x [m]", ylabel="z [m]", title="flange path (base frame)")
                ax.set_aspect("equal", adjustable="datalim")
            elif panel == "forces":
                labels = {"force_reference": "reference", "total_force": "total (patient + robot)",
                          "patient_force": _PATIENT_FORCE.get(kind, "patient"), "control_force": "robot"}
                # the reference dashed on top of the broad total it tracks: both stay visible
                style = {"force_reference": dict(ls="--", lw=1.4, color="k", zorder=5),
                         "total_force": dict(lw=3.0, color="C2", alpha=0.55, zorder=4),
                         "patient_force": dict(lw=0.9, color="C0"),
                         "control_force": dict(lw=0.9, color="C1")}
                for n in forces:
                    ax.plot(t, col(n), label=labels[n], **style[n])
                along = "along the path" if "force_reference" in forces else "along the sensor's axis"
                if kind == "isometric":
                    along = "along the push"
                ax.set(xlabel="t [s]", ylabel=f"force {along} [N]", title="forces")
                # below the axes: inside, the legend would cover the forces
                ax.legend(ncol=min(len(forces), 4), loc="upper center", bbox_to_anchor=(0.5, -0.2), frameon=False)
            elif panel == "error":
                if error == "radial_error":
                    ax.plot(t, col(error) * 1e3, lw=0.9)
                    what = {"moughamir": "distance to x_d", "teach-replay": "tracking error"}.get(kind, "radial error")
                    ax.set(xlabel="t [s]", ylabel=f"{what} [mm]", title=what)
                else:
                    ax.plot(t, col(error), lw=0.9)
                    ax.set(xlabel="t [s]", ylabel="commanded TCP speed [m/s]", title="teaching-in speed")
            elif panel == "trigger":
                ax.step(t, triggered, where="post", lw=1.0)
                ax.set_yticks([0, 1])
                ax.set_yticklabels(["off", "assisting"])
                ax.set_ylim(-0.2, 1.2)
                ax.set(xlabel="t [s]", title="triggered assistance")
            elif panel == "states":
                modes = col("mode")
                show_mode = len(np.unique(modes[modes >= 0])) > 1
                safety = col("safety_state")
                ax.step(t, safety, where="post", lw=1.0, color="C3", label="safety state")
                ax.set_yticks(range(len(io.SAFETY_NAMES)))
                ax.set_yticklabels(io.SAFETY_NAMES)
                ax.set_ylim(-0.3, len(io.SAFETY_NAMES) - 0.7)
                title = "safety state"
                if show_mode:
                    right = ax.twinx()
                    right.step(t, modes, where="post", lw=1.0, color="C0")
                    right.set_yticks(range(len(io.MODE_NAMES)))
                    right.set_yticklabels(io.MODE_NAMES, color="C0")
                    right.set_ylim(-0.3, len(io.MODE_NAMES) - 0.7)
                    title = "safety state (left) and mode (right)"
                ax.set(xlabel="t [s]", title=title)
        fig.suptitle(f"Session overview ({kind})" if kind else "Session overview", fontsize=11)
        fig.tight_layout()
    return fig
