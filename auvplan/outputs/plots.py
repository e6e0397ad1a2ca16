"""The paper's figures: 12 state panels and 6 thrust panels, several results overlaid."""
from __future__ import annotations

import numpy as np

from auvplan.config.loader import STATE_NAMES, STATE_UNITS

_GREEK = {"phi": r"$\phi$", "theta": r"$\theta$", "psi": r"$\psi$"}


def figure(**kw):
    """A :class:`matplotlib.figure.Figure` of its own: no pyplot, so the caller's backend
    and open figures are not touched (``fig.savefig`` renders it).
    """
    from matplotlib.figure import Figure

    return Figure(layout="constrained", **kw)


def summary_axes(figsize=(7, 4.5)):
    """(figure, axes) of one summary panel."""
    fig = figure(figsize=figsize)
    return fig, fig.subplots()


def plot_results(results, path, title=None):
    """Draw states and controls of one or more results and save to ``path``.

    Parameters
    ----------
    results : list of NlpResult or StppResult
        The first one's vehicle gives the thrust bounds drawn.
    path : str or Path or None
        PNG, PDF or SVG, by extension (None: not saved).

    Returns
    -------
    matplotlib.figure.Figure
        With 12 state axes and one per control (6 for body forces and moments).
    """
    mission = results[0].mission
    vehicle = mission.vehicle
    lo, hi = vehicle.thrust_min, vehicle.thrust_max
    names, units = vehicle.control_names, vehicle.control_units
    rows = 4 + -(-len(names) // 3)
    fig = figure(figsize=(14, 16 * rows / 6))
    axes = fig.subplots(rows, 3, sharex=True)
    # rows 0-1: eta, rows 2-3: nu, then the controls (tau, or the thruster forces)
    state_axes = [axes[r, c] for r in range(4) for c in range(3)]
    control_axes = [axes[r, c] for r in range(4, rows) for c in range(3)][:len(names)]
    for ax in [axes[r, c] for r in range(4, rows) for c in range(3)][len(names):]:
        ax.set_visible(False)
    for result in results:
        label = result.legend()
        for i, ax in enumerate(state_axes):
            ax.plot(result.time, result.state[:, i], label=label, lw=1.3)
        t, u = result.control_steps()
        # a thruster lag: the actual thrust, the states after the 12
        actual = np.asarray(result.state)[:, 12:12 + len(control_axes)]
        for j, ax in enumerate(control_axes):
            line = ax.plot(t, u[:, j], label=label, lw=1.3)[0]
            if actual.shape[1] == len(control_axes):
                ax.plot(result.time, actual[:, j], color=line.get_color(), lw=0.9, ls="-.",
                        label=f"{label}: actual thrust (lag)")
    vc = np.asarray(mission.current, float)
    if np.any(vc):  # the current on the path: where the water carries the start point
        t = np.array([0.0, max(float(r.time[-1]) for r in results)])
        for i, ax in enumerate(state_axes[:3]):
            ax.plot(t, results[0].state[0, i] + vc[i] * t, color="0.5", ls=":", lw=1.2,
                    label=f"drift with the current ({vc[0]:g}, {vc[1]:g}, {vc[2]:g}) m/s")
    _mark_waypoints(results[0], state_axes)
    for i, ax in enumerate(state_axes):
        name = _GREEK.get(STATE_NAMES[i], STATE_NAMES[i])
        ax.set_ylabel(f"{name} ({STATE_UNITS[i]})")
        ax.grid(alpha=0.3)
        for limit in mission.state_bounds[i]:     # the mission's state limits, dashed
            if np.isfinite(limit):
                ax.axhline(limit, color="k", ls="--", lw=0.8)
    for j, ax in enumerate(control_axes):
        ax.axhline(lo[j], color="k", ls="--", lw=0.8)
        ax.axhline(hi[j], color="k", ls="--", lw=0.8)
        label = f"$\\tau_{{{names[j]}}}$" if not vehicle.thrusters else names[j]
        ax.set_ylabel(f"{label} ({units[j]})")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=8, loc="best")
    water = (f"; current ({vc[0]:g}, {vc[1]:g}, {vc[2]:g}) m/s, its drift dotted"
             if np.any(vc) else "")
    fig.suptitle(title or f"mission {mission.name}: states over ground (rows 1-4) and "
                          f"controls (below, bounds and state limits dashed{water})")
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def _mark_waypoints(result, state_axes):
    """The legs' ends as dotted vertical lines, and each waypoint's given components
    as black diamonds at the time the plan reaches it.
    """
    legs = result.legs
    waypoints = result.mission.waypoints if result.mission is not None else ()
    for leg, w in zip(legs[:-1], waypoints):
        t = leg.start + leg.duration
        for i, ax in enumerate(state_axes):
            ax.axvline(t, color="0.6", ls=":", lw=0.8)
            if np.isfinite(w.state[i]):
                ax.plot([t], [w.state[i]], "kD", ms=4)


#: How a waypoint that gives one horizontal coordinate is drawn in the plan view.
_GIVEN = {"color": "k", "ls": "--", "lw": 0.8}


def plot_route(results, path, title=None):
    """The route of one or more results: a plan view (east y across, north x up) and
    the depth profile z(t) (down is down), the waypoints marked (a circle of radius r
    for one passed ``within`` r), and each leg's duration.

    Parameters
    ----------
    results : list of NlpResult or StppResult
        Of one mission (the first one's waypoints are drawn).
    path : str or Path or None
        PNG, PDF or SVG, by extension (None: not saved).

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: the plan view and the depth profile.
    """
    mission = results[0].mission
    fig = figure(figsize=(12, 5.5))
    plan, depth = fig.subplots(1, 2, width_ratios=(1.1, 1.0))
    for result in results:
        label = result.legend()
        line = plan.plot(result.state[:, 1], result.state[:, 0], lw=1.4, label=label)[0]
        depth.plot(result.time, result.state[:, 2], lw=1.4, color=line.get_color(),
                   label=label)
        for leg in (result.legs)[:-1]:
            depth.axvline(leg.start + leg.duration, color=line.get_color(), ls=":", lw=0.8)
    ends = [mission.initial_state, *[w.state for w in mission.waypoints],
            mission.final_state]
    legs = results[0].legs
    for k, state in enumerate(ends):
        x, y = state[0], state[1]
        inner = 0 < k < len(ends) - 1
        name = "start" if k == 0 else "end" if not inner else f"W{k}"
        r = mission.waypoints[k - 1].within if inner else 0.0
        if np.isfinite(x) and np.isfinite(y):
            plan.plot([y], [x], "kD" if inner else "ks", ms=6)
            plan.annotate(name, (y, x), textcoords="offset points", xytext=(6, 6),
                          fontsize=9)
            if r > 0:
                from matplotlib.patches import Circle

                plan.add_patch(Circle((y, x), r, fill=False, ls="--", color="k", lw=0.8))
        elif np.isfinite(x) or np.isfinite(y):   # one coordinate given: a line
            line = plan.axhline(x, **_GIVEN) if np.isfinite(x) else plan.axvline(y, **_GIVEN)
            line.set_label(f"{name}: {'x' if np.isfinite(x) else 'y'} = "
                           f"{x if np.isfinite(x) else y:g} m" + (f" (within {r:g} m)"
                                                                    if r else ""))
        if inner and np.isfinite(state[2]) and len(legs) == len(ends) - 1:
            t = legs[k - 1].start + legs[k - 1].duration   # the depth given, when reached
            depth.errorbar([t], [state[2]], yerr=[[r], [r]] if r else None, fmt="kD",
                           ms=5, capsize=3)
            depth.annotate(name, (t, state[2]), textcoords="offset points", xytext=(6, 6),
                           fontsize=9)
    for limit in mission.state_bounds[2]:
        if np.isfinite(limit):
            depth.axhline(limit, color="k", ls="--", lw=0.8)
    draw_ocean(plan, depth, results[0])
    if len(legs) > 1:
        plan.set_title("legs: " + ", ".join(f"{leg.duration:.1f}" for leg in legs) + " s",
                       fontsize=9)
    plan.set_xlabel("y, east (m)")
    plan.set_ylabel("x, north (m)")
    plan.set_aspect("equal", adjustable="datalim")
    plan.grid(alpha=0.3)
    plan.legend(fontsize=8, loc="best")
    depth.set_xlabel("time (s)")
    depth.set_ylabel("z, depth (m)")
    depth.invert_yaxis()
    depth.grid(alpha=0.3)
    fig.suptitle(title or f"mission {mission.name}: plan view (waypoints W1...) and depth "
                          f"profile (legs' ends dotted)")
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def draw_ocean(plan, depth, result) -> None:
    """The water the route goes through, under it: the current's arrows (at the route's
    mean depth, at the start's time), the seabed's depth contours and, on the depth
    profile, the seabed less the altitude under the route; the keep-out zones as
    circles (their depth ranges on the profile).
    """
    from matplotlib.patches import Circle

    from auvplan.model.field import Evaluator, second_order
    from auvplan.model.ops import NUMPY
    from auvplan.model.problem import Problem

    mission = result.mission
    if mission.current_field is None and mission.seabed is None and not mission.keep_out:
        return
    problem = Problem.from_mission(mission)
    from pathlib import Path

    sources = [f"{name}: {Path(g.file).name} ({g.sha256[:8]})" for name, g in
               (("current", mission.current_field),
                ("seabed", None if mission.seabed is None else mission.seabed.grid)) if g]
    if mission.start_time:
        sources.append(f"t = 0 at {mission.start_time}")
    if sources:
        plan.text(0.01, 0.01, "; ".join(sources), transform=plan.transAxes, fontsize=7,
                  va="bottom", color="0.3")
    xs, ys = result.state[:, 0], result.state[:, 1]
    pad = 0.25 * max(np.ptp(xs), np.ptp(ys), 1.0)
    gx = np.linspace(xs.min() - pad, xs.max() + pad, 60)
    gy = np.linspace(ys.min() - pad, ys.max() + pad, 60)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    point = {"x": X.ravel(), "y": Y.ravel(),
             "z": np.full(X.size, float(np.mean(result.state[:, 2])))}
    if problem.seabed is not None:   # (depth None: the plan view alone)
        sb = problem.seabed
        d = second_order(sb, np.column_stack([point[a] for a in sb.axes]))[0][:, 0]
        cs = plan.contour(Y, X, d.reshape(X.shape), levels=10, cmap="Blues", linewidths=0.8)
        plan.clabel(cs, fontsize=7, fmt="%g m")
        under = second_order(sb, np.column_stack([result.state[:, "xyz".index(a)]
                                                  for a in sb.axes]))[0][:, 0]
    if problem.seabed is not None and depth is not None:
        depth.fill_between(result.time, under, under.max() + 1.0, color="0.8",
                           label="seabed")
        depth.plot(result.time, under - problem.altitude, "k--", lw=0.8,
                   label=f"seabed less {problem.altitude:g} m")
        depth.legend(fontsize=8, loc="best")
    field = problem.model.field
    if field is not None:
        sub = (slice(None, None, 5), slice(None, None, 5))
        pts = {a: v.reshape(X.shape)[sub].ravel() for a, v in point.items()}
        pts["t"] = np.zeros_like(pts["x"])   # a current that varies in time: at t = 0
        values, _ = Evaluator(field.structure, field.parameters.tolist())(
            {a: pts[a] for a in field.axes}, NUMPY)
        vn = (values[0] if values[0] is not None else 0.0) + problem.model.current[0]
        ve = (values[1] if values[1] is not None else 0.0) + problem.model.current[1]
        # arrows to one scale: 0.1 m/s (or the fastest shown) is a tenth of the view
        peak = max(float(np.max(np.hypot(ve, vn))), 0.1)
        length = 0.1 * float(max(np.ptp(gx), np.ptp(gy))) / peak   # m per m/s
        plan.quiver(pts["y"], pts["x"], ve, vn, color="tab:cyan", alpha=0.8,
                    angles="xy", scale_units="xy", scale=1.0 / length, width=0.003,
                    label="current")
    for z in problem.keep_out:
        plan.add_patch(Circle((z.y, z.x), z.radius, color="tab:red", alpha=0.35))
        if depth is not None and (np.isfinite(z.top) or np.isfinite(z.bottom)):
            near = np.hypot(xs - z.x, ys - z.y) < z.radius
            if near.any():
                depth.fill_between(result.time, max(z.top, -1.0), z.bottom, where=near,
                                   color="tab:red", alpha=0.3)


def plot_pmp(result, report, path):
    """Switching functions (a :class:`~auvplan.analysis.pmp.PmpReport`) over the
    controls, one panel per thrust component.
    """
    from auvplan.config.loader import CONTROL_NAMES

    n = report.switching.shape[1]
    names = list(report.consistency) or list(CONTROL_NAMES[:n])
    fig = figure(figsize=(10, 2.2 * n))
    axes = fig.subplots(n, 1, sharex=True)
    for j, ax in enumerate(np.atleast_1d(axes)):
        ax.step(result.time[:-1], result.control[:, j], where="post", color="C0",
                label="thrust")
        ax.set_ylabel(f"{names[j]} (control)", color="C0")
        ax2 = ax.twinx()
        ax2.plot(report.time, report.switching[:, j], color="C3", label="$\\varphi$")
        ax2.axhline(0, color="C3", lw=0.6, ls=":")
        ax2.set_ylabel(f"switching function of {names[j]}", color="C3")
        for a, b in report.singular_arcs.get(names[j], []):
            ax.axvspan(a, b, color="0.85", zorder=0)
        ax.set_title(f"{names[j]}: consistency "
                     f"{report.consistency.get(names[j], float('nan')):.3f}",
                     fontsize=9, loc="left")
    np.atleast_1d(axes)[-1].set_xlabel("time (s)")
    fig.suptitle(f"switching functions and thrust (H = {report.hamiltonian_mean:.4f}, "
                 f"spread {report.hamiltonian_spread:.1e}; grey: singular arcs)")
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def plot_flights(rows, path, how):
    """The flown paths around each plan (plan view, closed loop where there is one) and
    histograms of the terminal position miss (``how``: the
    :class:`~auvplan.analysis.montecarlo.Perturbation`); returns the Figure (saved to ``path``
    unless None).
    """
    fig = figure(figsize=(12, 4.5))
    axes = fig.subplots(1, 2)
    for row in rows:
        mode = "closed_loop" if row.closed_loop is not None else "open_loop"
        paths = row.raw[mode]["paths"]
        for k in range(min(paths.shape[2], 50)):
            axes[0].plot(paths[:, 1, k], paths[:, 0, k], lw=0.5, alpha=0.4)
        axes[0].plot(row.reference[:, 1], row.reference[:, 0], color="k", lw=1.5,
                     label=f"{row.plan}, T = {row.final_time:.2f} s (plan)")
        for m in row.modes():
            miss = row.raw[m]["position"]
            axes[1].hist(np.log10(np.maximum(miss, 1e-6)), bins=30, alpha=0.5,
                         label=f"{row.plan}, T = {row.final_time:.2f} s, "
                               f"{m.replace('_', ' ')}")
    axes[0].set_xlabel("y (m, east)")
    axes[0].set_ylabel("x (m, north)")
    axes[0].set_title("flown paths (plan view)")
    axes[0].set_aspect("equal", adjustable="datalim")
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("log10 terminal position miss (m)")
    axes[1].set_ylabel("vehicles")
    axes[1].legend(fontsize=8)
    fig.suptitle(f"plans flown on vehicles within ±{100 * how.spread:g} % (current "
                 f"±{how.current_spread:g} m/s, lag ±{100 * how.lag_spread:g} %)")
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
