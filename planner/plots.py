"""Pictures of a plan (matplotlib, Agg): the map, kappa along the survey, tracking."""

from __future__ import annotations

import functools
import io

import numpy as np

from .timed_score import travel_direction
from .verdicts import Verdict


def _figure(nrows: int = 0, ncols: int = 1, **kw):
    """A figure drawn by Agg, without pyplot (no global figure manager, nothing to close, and
    pyplot's import spared): with nrows, also its grid of axes (``Figure.subplots``)."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=kw.pop("figsize"), dpi=kw.pop("dpi"))
    return fig if nrows == 0 else (fig, fig.subplots(nrows, ncols, **kw))


def _plain_log(axis) -> None:
    """Label a log axis with plain numbers (1, 10, 100, 1e+03), not typeset powers of ten (whose
    mathematical text takes longer to lay out than the rest of a picture)."""
    from matplotlib.ticker import LogFormatter
    axis.set_major_formatter(LogFormatter())
    axis.set_minor_formatter(LogFormatter(labelOnlyBase=False))       # labelled on a short axis


def _png(fig, tight: bool = True) -> bytes:
    """The figure as PNG bytes: cropped to what it draws (``tight``: a layout pass more), or
    as laid out (a figure whose margins are set)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=fig.dpi, bbox_inches="tight" if tight else None)
    return buf.getvalue()


@functools.cache
def warm_up() -> None:
    """Import what the pictures need and draw a small one (a colour bar, log axes, text, a PNG
    written), so that fonts, caches and lazily imported parts are loaded: how a helper process
    (:mod:`fieldplan.helper`) gets ready to draw while the plan is being made. Once a process
    (and the processes forked from it after): a second call returns at once."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import LogNorm
    fig, ax = _figure(1, figsize=(2, 2), dpi=40)
    lc = LineCollection([np.array([[0.0, 1.0], [1.0, 2.0]])], cmap="viridis", norm=LogNorm(vmin=1.0, vmax=10.0))
    lc.set_array(np.array([2.0]))
    ax.add_collection(lc)
    ax.quiver([0.0], [1.0], [1.0], [0.0])
    ax.semilogy([0.0, 1.0], [1.0, 2.0], lw=1, label="a")
    ax.annotate("a", (0.5, 1.5), xytext=(4, 4), textcoords="offset points", fontsize=8)
    _plain_log(fig.colorbar(lc, ax=ax).ax.yaxis)
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title("a\nb", fontsize=10)
    fig.tight_layout()
    _png(fig)


#: The pictures a plan's helper draws at once: the map and the kappa picture.
PICTURE_LANES = 2


def picture_helper():
    """A helper process (:func:`fieldplan.helper.start`) that gets ready to draw a plan's
    pictures on the other core (:func:`warm_up`) while the caller plans: what
    :func:`fieldplan.planner.plan_files` takes to draw them beside the caller, the map and the
    kappa picture at once (two lanes: :data:`PICTURE_LANES`). None on one core or where no
    helper can be forked."""
    import os
    from fieldplan import helper
    return helper.start(warm_up, lanes=PICTURE_LANES) if (os.cpu_count() or 1) >= 2 else None


#: Arrows of the direction of travel per leg on the map, and their length (a fraction of the
#: map's width).
ARROWS_PER_LEG = 6
ARROW_FRACTION = 1 / 45
#: An ICR farther than this (m) from every wheel is drawn as straight driving (a gap in the
#: kappa picture): a smoothed straight run turns at rounding-level yaw rates, whose ICR lies
#: anywhere from 1e12 m to infinity.
ICR_STRAIGHT_M = 1e3
#: The kappa picture's margins (fractions of its 11 x 6 in): room for its two-line axis label,
#: tick labels of five characters and half of one at the right end of the distance axis.
KAPPA_MARGINS = {"left": 0.095, "right": 0.975, "bottom": 0.095, "top": 0.975, "hspace": 0.08}
#: Colour of the arrows and dashes of the stretches driven in reverse.
REVERSE_COLOUR = "#c71585"


def turning_icr(icr_m):
    """ICR distances (m) with those of straight driving (beyond :data:`ICR_STRAIGHT_M`, or inf)
    as nan: what the pictures and the page draw.

    >>> turning_icr(np.array([0.5, 2e3, np.inf])).tolist()
    [0.5, nan, nan]
    """
    icr_m = np.asarray(icr_m, dtype=float)
    return np.where(icr_m < ICR_STRAIGHT_M, icr_m, np.nan)


def direction_arrows(smp, count: int = ARROWS_PER_LEG):
    """Where to draw arrows of the direction of travel along a sampled trajectory: ``count``
    points evenly spread by distance, where the robot moves.

    Parameters
    ----------
    smp : dict
        A trajectory's samples (``Trajectory.sample``: ``pose``, ``v``, ``xi_dot``).
    count : int, optional
        Arrows along the leg.

    Returns
    -------
    at : numpy.ndarray of int, shape (A,)
        Sample indices.
    u : numpy.ndarray, shape (A, 2)
        Unit vectors of the direction of travel (world frame).

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 11)
    >>> smp = {"pose": np.c_[t, 0 * t, 0 * t], "v": np.ones(11), "xi_dot": np.c_[-np.ones(11), 0 * t, 0 * t]}
    >>> at, u = direction_arrows(smp, 2)
    >>> at.tolist(), u.tolist()
    ([3, 8], [[-1.0, 0.0], [-1.0, 0.0]])
    """
    pts = np.asarray(smp["pose"])[:, :2]
    d = np.r_[0.0, np.cumsum(np.hypot(*np.diff(pts, axis=0).T))]
    if d[-1] <= 0:
        return np.zeros(0, dtype=int), np.zeros((0, 2))
    at = np.clip(np.searchsorted(d, (np.arange(count) + 0.5) * d[-1] / count), 0, len(d) - 1)
    at = at[np.asarray(smp["v"])[at] > 0]
    xy = np.asarray(smp["xi_dot"])[at, :2]
    return at, xy / np.linalg.norm(xy, axis=1)[:, None]


def map_data(plan) -> dict:
    """What the map draws of a plan (:func:`draw_map`), as plain arrays, numbers and text: the
    field's outlines, rows, obstacles and waypoints; each rejected candidate's line and worst
    point; each planned leg sampled at 600 instants (position, kappa, way of travel, arrows);
    the title's figures. Light enough to send to another process
    (:mod:`fieldplan.helper`)."""
    f = plan.field
    c = plan.config
    rejected, legs = [], []
    for leg in plan.legs:
        for cand in leg.candidates:
            if cand.verdict is Verdict.REJECTED and cand.smoothed:
                rejected.append((cand.path_xy, cand.worst_xy))
        if leg.trajectory is None:
            continue
        smp = leg.trajectory.sample(np.linspace(0, leg.trajectory.duration_s, 600))
        k = np.where(smp["v"] > c.controller.engagement_speed_m_s, smp["kappa"], 1.0)
        at, u = direction_arrows(smp)
        legs.append({"xy": smp["pose"][:, :2], "kappa": k, "way": travel_direction(smp["twist"], smp["v"]),
                     "arrows_at": at, "arrows_u": u})
    dist = sum(leg.chosen.timed.distance_m for leg in plan.legs if leg.chosen is not None and leg.chosen.timed)
    return {"name": f.name, "kappa_limit": c.kappa_limit,
            "outlines": [(np.asarray(g.exterior.coords)[:, :2], [np.asarray(h.coords)[:, :2] for h in g.interiors])
                         for g in getattr(f.boundary, "geoms", [f.boundary])],
            "rows": [np.asarray(r.line.coords)[:, :2] for r in f.rows],
            "obstacles": [np.asarray(ob.exterior.coords)[:, :2] for ob in f.obstacles],
            "waypoints": [(w.id, tuple(w.xy)) for w in f.waypoints],
            "rejected": rejected, "legs": legs,
            "planned": sum(leg.success for leg in plan.legs), "legs_total": len(plan.legs),
            "reverse_m": sum(leg.reverse_m or 0.0 for leg in plan.legs), "distance_m": dist}


def draw_map(d: dict) -> bytes:
    """The map of :func:`map_data` as PNG bytes: the field, rows, obstacles, waypoints; legs
    coloured by kappa on one scale, with arrows of the direction of travel (black forward,
    magenta in reverse, where the leg is also dashed); rejected candidates faint with a marker
    at their worst point."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import LogNorm
    fig, ax = _figure(1, figsize=(10, 10), dpi=120)
    for outline, holes in d["outlines"]:
        ax.fill(outline[:, 0], outline[:, 1], color="#eef3e2", zorder=0)
        ax.plot(outline[:, 0], outline[:, 1], color="#556b2f", lw=1.5, zorder=1)
        for hole in holes:
            ax.fill(hole[:, 0], hole[:, 1], color="#9fb7d8", zorder=1)
    if d["rows"]:
        ax.add_collection(LineCollection(d["rows"], colors="#8fbc8f", linewidths=0.3, zorder=2))
    for ob in d["obstacles"]:
        ax.fill(ob[:, 0], ob[:, 1], color="#5b7fb0", alpha=0.8, zorder=3)
    kmax = d["kappa_limit"]
    norm = LogNorm(vmin=1.0, vmax=max(kmax * 2.0, 2.0))
    mappable = None
    for xy, w in d["rejected"]:
        ax.plot(xy[:, 0], xy[:, 1], color="0.45", lw=0.6, alpha=0.35, zorder=4)
        if w is not None:
            ax.plot(*w, marker="x", color="#b22222", ms=5, alpha=0.7, zorder=5)
    for leg in d["legs"]:
        pts, k, way, at, u = leg["xy"], leg["kappa"], leg["way"], leg["arrows_at"], leg["arrows_u"]
        segs = np.stack([pts[:-1], pts[1:]], 1)
        lc = LineCollection(segs, cmap="viridis", norm=norm, linewidths=2.2, zorder=6)
        lc.set_array(np.clip(k[:-1], 1.0, norm.vmax))
        mappable = ax.add_collection(lc)
        if (way[:-1] < 0).any():
            ax.add_collection(LineCollection(segs[way[:-1] < 0], colors=REVERSE_COLOUR, linewidths=1.0,
                                             linestyles=(0, (2, 2)), zorder=6.5))
        if len(at):
            ax.quiver(pts[at, 0], pts[at, 1], u[:, 0], u[:, 1], angles="xy", pivot="mid", zorder=7,
                      scale=1 / ARROW_FRACTION, width=0.004, headwidth=4, headlength=5,
                      color=np.where(way[at][:, None] < 0, REVERSE_COLOUR, "#111111").ravel().tolist())
    for name, xy in d["waypoints"]:
        ax.plot(*xy, "o", color="#d2691e", ms=6, zorder=7)
        ax.annotate(name, xy, xytext=(4, 4), textcoords="offset points", fontsize=8, zorder=8)
    if mappable is not None:
        cb = fig.colorbar(mappable, ax=ax, shrink=0.7)
        cb.set_label("kappa(delta) along the planned legs")
        _plain_log(cb.ax.yaxis)
        cb.ax.axhline(kmax, color="red", lw=1.5)
    ax.set_aspect("equal")
    ax.set_xlabel("East [m]")
    ax.set_ylabel("North [m]")
    dist = d["distance_m"]
    ax.set_title(f"{d['name']}: {d['planned']}/{d['legs_total']} legs planned, kappa limit {kmax:.1f}, "
                 f"{100 * d['reverse_m'] / dist if dist > 0 else 0:.0f} % of the way in reverse\n"
                 "arrows: way of travel (magenta, dashed: reverse); grey: rejected, x: their worst point",
                 fontsize=10)
    ax.autoscale_view()
    return _png(fig)


def kappa_data(plan) -> dict:
    """What the kappa picture draws of a plan (:func:`draw_kappa`): each planned leg sampled at
    800 instants, its distance along the survey, kappa (nan at rest) and ICR distance (nan
    driving straight); the limits. Light enough to send to another process."""
    legs, s0 = [], 0.0
    for leg in plan.legs:
        if leg.trajectory is None:
            continue
        tr = leg.trajectory
        smp = tr.sample(np.linspace(0, tr.duration_s, 800))
        legs.append({"index": leg.index, "s0": s0, "s": s0 + smp["s"],
                     "kappa": np.where(smp["v"] > plan.config.controller.engagement_speed_m_s, smp["kappa"], np.nan),
                     "icr_m": turning_icr(smp["icr_distance_m"])})
        s0 += tr.path.length_m
    return {"legs": legs, "kappa_limit": plan.config.kappa_limit, "d_min_m": plan.config.d_min_m,
            "legs_total": len(plan.legs)}


def draw_kappa(d: dict) -> bytes:
    """The kappa picture of :func:`kappa_data` as PNG bytes (:func:`kappa_figure`)."""
    return _png(kappa_figure(d), tight=False)


def kappa_figure(d: dict):
    """The kappa picture of :func:`kappa_data`: kappa and ICR-to-wheel distance against
    distance along the survey, limits drawn; a matplotlib Figure of 11 x 6 in at 110 dpi, its
    margins :data:`KAPPA_MARGINS`."""
    fig, (a1, a2) = _figure(2, 1, figsize=(11, 6), dpi=110, sharex=True)
    for leg in d["legs"]:
        a1.semilogy(leg["s"], leg["kappa"], lw=1, label=f"leg {leg['index']}")
        a2.semilogy(leg["s"], leg["icr_m"], lw=1)
        a1.axvline(leg["s0"], color="0.85", lw=0.5)
    a1.axhline(d["kappa_limit"], color="red", ls="--", label="kappa limit")
    a2.axhline(d["d_min_m"], color="red", ls="--", label="least ICR distance")
    a1.set_ylabel("kappa(delta)")
    a2.set_ylabel(f"ICR to nearest wheel [m]\n(gap: straight, ICR beyond {ICR_STRAIGHT_M:g} m)")
    for ax in (a1, a2):
        _plain_log(ax.yaxis)
    a2.set_xlabel("distance along the survey (path length incl. rotation) [m]")
    a1.legend(loc="upper right", fontsize=7, ncol=1 + d["legs_total"] // 6)     # legs in the colours of both
    a2.legend(loc="upper right")
    # margins set, not found: the labels are the same text on every plan and the log axes'
    # tick labels at most five characters wide (a tight layout drew the figure twice more)
    fig.subplots_adjust(**KAPPA_MARGINS)
    return fig


def tracking_png(rows) -> bytes:
    """Reference against actual path, tracking error and kappa against time. rows: list of
    (leg index, SimResult)."""
    fig = _figure(figsize=(12, 8), dpi=110)
    a0 = fig.add_subplot(1, 2, 1)
    a1 = fig.add_subplot(2, 2, 2)
    a2 = fig.add_subplot(2, 2, 4, sharex=a1)
    t0 = 0.0
    for i, res in rows:
        a0.plot(res.reference[:, 0], res.reference[:, 1], "k:", lw=1)
        a0.plot(res.pose[:, 0], res.pose[:, 1], lw=1)
        a1.plot(t0 + res.t, np.hypot(res.error[:, 0], res.error[:, 1]), lw=1)
        a2.semilogy(t0 + res.t, res.kappa, lw=1)
        t0 += res.t[-1]
    a0.set_aspect("equal")
    a0.set(xlabel="East [m]", ylabel="North [m]", title="reference (dotted) and actual path")
    a1.set(ylabel="position error [m]")
    a2.set(ylabel="kappa(delta)", xlabel="time [s]")
    fig.tight_layout()
    return _png(fig)


def evaluation_png(ev) -> bytes:
    """Max kappa against max tracking error per run, by verdict, limits drawn; and the
    stability rate by kappa bin."""
    fig, (a1, a2) = _figure(1, 2, figsize=(12, 5), dpi=110)
    colours = {"accepted": "#2e8b57", "rejected": "#b22222"}
    allk = []
    for verdict in ("accepted", "rejected"):
        ks, es = [], []
        for r in ev.runs:
            if (r["verdict"] == "accepted") != (verdict == "accepted"):
                continue
            k = min(float(r["max_kappa"]), 1e12)
            ks += [k] * len(r["status"])
            es += list(np.minimum(r["max_error"], 5.0))
        if ks:
            a1.scatter(ks, es, s=6, alpha=0.3, color=colours[verdict], label=f"{verdict} ({len(ks)} runs)")
            allk += ks
    a1.set_xscale("log")
    a1.set_yscale("log")
    a1.axvline(ev.kappa_limit, color="k", ls="--", label=f"the plan's kappa limit {ev.kappa_limit:.1f}")
    a1.axhline(1.0, color="0.5", ls=":", label="divergence threshold 1 m")
    a1.set(xlabel="max kappa(delta) of the candidate (scored at cruise speed)", ylabel="max position error [m]")
    a1.legend(fontsize=8)
    if allk:
        edges = np.logspace(0, np.log10(max(allk)) + 0.01, 12)
        rate, mids, n = [], [], []
        for lo, hi in zip(edges[:-1], edges[1:]):
            ok = tot = 0
            for r in ev.runs:
                if lo <= min(float(r["max_kappa"]), 1e12) < hi:
                    ok += int(np.sum(r["status"] == "tracked"))
                    tot += len(r["status"])
            if tot:
                rate.append(ok / tot)
                mids.append(np.sqrt(lo * hi))
                n.append(tot)
        a2.semilogx(mids, rate, "o-")
        for x, y, m in zip(mids, rate, n):
            a2.annotate(str(m), (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
    a2.axvline(ev.kappa_limit, color="k", ls="--")
    a2.set(xlabel="max kappa bin", ylabel="share of runs tracked", ylim=(-0.05, 1.05),
           title="stability rate by kappa (runs per bin marked)")
    fig.tight_layout()
    return _png(fig)


def calibration_png(cal) -> bytes:
    """The calibration: share tracked per kappa bin with its Wilson interval and the monotone
    fit, and the 95th-percentile tracking error with its upper bound, the fit and the budget;
    the two limits drawn."""
    fig, (a1, a2) = _figure(1, 2, figsize=(12, 5), dpi=110)
    mids = np.array([np.sqrt(b["lo"] * b["hi"]) for b in cal.bins])
    share = np.array([b["tracked"] / b["runs"] for b in cal.bins])
    lo = np.array([b["wilson95"][0] for b in cal.bins])
    hi = np.array([b["wilson95"][1] for b in cal.bins])
    a1.errorbar(mids, share, yerr=[np.maximum(share - lo, 0.0), np.maximum(hi - share, 0.0)], fmt="o", capsize=3,
                label="tracked (Wilson 95 %)")
    a1.semilogx(mids, [b["tracked_fit"] for b in cal.bins], "-", label="monotone fit")
    a1.axhline(0.99, color="0.5", ls=":", label="99 %")
    a2.set_xscale("log")
    big = 10.0
    e = [b["error_p95_m"] if b["error_p95_m"] is not None else big for b in cal.bins]
    eu = [b["error_p95_upper_m"] if b["error_p95_upper_m"] is not None else big for b in cal.bins]
    ef = [b["error_p95_fit_m"] if b["error_p95_fit_m"] is not None else big for b in cal.bins]
    a2.loglog(mids, e, "o", label="95th percentile of max error")
    a2.loglog(mids, eu, "v", alpha=0.6, label="its upper bound (95 %)")
    a2.loglog(mids, ef, "-", label="monotone fit")
    a2.axhline(cal.error_budget_m, color="0.5", ls=":", label=f"error budget {100 * cal.error_budget_m:.1f} cm")
    for ax in (a1, a2):
        for value, name, ls in ((cal.kappa_stable, "kappa_stable", "--"), (cal.kappa_precise, "kappa_precise", "-.")):
            if value is not None:
                ax.axvline(value, color="k", ls=ls, label=f"{name} {value:.3g}")
        ax.set_xlabel("max kappa(delta) of the manoeuvre (at cruise speed)")
        ax.legend(fontsize=8)
    a1.set(ylabel="share of runs tracked", ylim=(-0.05, 1.05))
    a2.set(ylabel="max position error [m] (failed runs off the top)")
    fig.tight_layout()
    return _png(fig)
