"""The paper's Figures 3-6 from a sweep's records, and the path views they share
(matplotlib, imported lazily).

- ``fig3_fitness.png``: per generation, the fitness (Eq 10) of the path each UAV's
  optimiser holds as its best, one panel per algorithm (run 0). The best is chosen by the
  penalised cost of that generation, which moves (the paper protocol re-scores every
  UAV's paths against the others' current paths and the adjusted speeds; the joint
  protocol ranks whole plans by their summed cost), so a curve can rise: the caption
  says so;
- ``fig4_flight_time.png``: each UAV's flight time per generation after the time
  adjustment (the joint protocol: at its on-time speed), one panel per algorithm (run 0);
- ``fig5_paths.png``: the planned paths of run 0, one row per algorithm: a 3D view over
  the terrain, a top view over its contour lines, and each path's height above the
  terrain along the distance flown, against the minimum ``H_min`` (Eq 6), which shows
  the clearance the 3D view hides;
- ``fig6_boxplots.png``: box plots over all runs (their number in the title) of (a) the
  flight-time error and (b) the arrival spread ``max - min``, per algorithm.

Every figure names the scenario it shows (``seed S`` for one run, as ``uav-tw plan``
writes; ``run 0 of N, seed S`` for a sweep) and the protocol. UAV ``i`` has one colour
(:func:`uav_timewindow_env.rendering.uav_colour`) for its line, its start (o) and its goal
slot (*) in every panel, and one key per figure names the UAVs and the markers.
:func:`plot_paths`, :func:`plot_top_view`, :func:`plot_clearance` and :func:`add_key`
draw onto given axes (``uav-tw evaluate`` draws the flown trajectories with
:func:`path_rows_figure`); the ``*_figure`` functions return the figures that
:func:`write_figures` saves. UAV ``u``'s artists carry the gid ``"path u"``, ``"start u"``,
``"goal u"``, ``"failed u"``, ``"clearance u"`` or ``"history u"`` (what the tests read back).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uav_timewindow_env.rendering import TERRAIN_CMAP, uav_colour

from ..planning.time_sync import SYNC_PRESETS

__all__ = [
    "FIGURES",
    "add_key",
    "boxplot_figure",
    "clearance_profile",
    "fitness_figure",
    "flight_time_figure",
    "path_rows_figure",
    "paths_figure",
    "plot_clearance",
    "plot_paths",
    "plot_top_view",
    "protocol_label",
    "scene_label",
    "write_figures",
]

_NAMES = {"gwo": "GWO", "wpa": "WPA (paper's GWO)", "pso": "PSO", "afsa": "AFSA (AFO)",
          "ga": "GA"}
_EDGE = {"edgecolors": "black", "linewidths": 0.6}


def _plt():
    from uav_timewindow_env.rendering import require_matplotlib

    return require_matplotlib()


def protocol_label(config) -> str:
    """The protocol and the reading of the paper it was run under: ``joint protocol``, or
    ``paper protocol,`` then the time adjustment (``sync paper`` / ``sync consensus`` when
    it is one of the presets, else ``speeds S, Eqs 18-20 once`` / ``... to their fixed
    point``), then every other reading that differs from the default: ``fixed scenario``,
    ``goal slot radius G`` (``one goal point`` for 0) and ``N waypoint(s)``."""
    if config.protocol != "paper":
        return "joint protocol"
    start, rounds = config.reading
    preset = next((n for n, v in SYNC_PRESETS.items() if v == (start, rounds)), None)
    parts = ["paper protocol",
             f"sync {preset}" if preset is not None else
             f"speeds {start}, Eqs 18-20 {'once' if rounds == 'once' else 'to their fixed point'}"]
    if config.scenario != "fresh":
        parts.append(f"{config.scenario} scenario")
    if config.goal_slot_radius != 5.0:
        parts.append("one goal point" if config.goal_slot_radius == 0
                     else f"goal slot radius {config.goal_slot_radius:g}")
    if config.n_waypoints != 4:
        parts.append(f"{config.n_waypoints} waypoint{'s' if config.n_waypoints > 1 else ''}")
    return ", ".join(parts)


def scene_label(config) -> str:
    """What a figure shows: the scenario (``seed S`` for one run, ``run 0 of N, seed S``
    for a sweep) and the protocol with its reading (:func:`protocol_label`)."""
    where = (f"seed {config.seed}" if config.runs == 1
             else f"run 0 of {config.runs}, seed {config.seed}")
    return f"{where}; {protocol_label(config)}"


# --------------------------------------------------------------------------- the curves


def _history_figure(records, algorithms, key: str, ylabel: str, title: str, caption: str):
    plt = _plt()
    n = len(algorithms)
    cols = min(n, 3)
    rows = int(np.ceil(n / cols))
    fig = plt.figure(figsize=(max(6.4, 4.4 * cols), 3.1 * rows + 1.6), layout="constrained")
    grid = fig.add_gridspec(rows + 1, cols, height_ratios=(0.1, *([1] * rows)))
    axes = np.array([[fig.add_subplot(grid[r + 1, c]) for c in range(cols)]
                     for r in range(rows)])
    n_uavs = 0
    for ax, alg in zip(axes.flat, algorithms, strict=False):
        rec = _first_with(records, alg, key)
        if rec is None:
            ax.set_visible(False)
            continue
        hist = np.asarray(rec[key])
        gens = np.arange(1, hist.shape[0] + 1)
        n_uavs = max(n_uavs, hist.shape[1])
        for u in range(hist.shape[1]):
            ax.plot(gens, hist[:, u], lw=1.5, color=uav_colour(u), label=f"UAV {u + 1}",
                    gid=f"history {u}")
        ax.set_title(_NAMES.get(alg, alg))
        ax.set_xlabel("generation")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    add_key(fig.add_subplot(grid[0, :]), n_uavs, markers=False)
    fig.suptitle(title)
    fig.supxlabel(caption, fontsize=8.5, wrap=True)
    return fig


def fitness_figure(records, algorithms: Sequence[str], config):
    """Figure 3: the fitness (Eq 10) of each UAV's best path per generation (run 0)."""
    if config.protocol == "paper":
        what = "Fitness of the path each UAV's optimiser holds as best"
        why = ("the paper protocol re-scores every UAV's paths each generation against the"
               " other UAVs' current paths and the adjusted speeds")
    else:
        what = "Fitness of each UAV's path in the best joint plan"
        why = "the joint protocol ranks whole plans by the sum of the UAVs' costs"
    caption = (f"Best = the lowest penalised cost ({_penalty_text()}) of that generation;"
               f" {why}, so the cost moves and a UAV's curve can rise.")
    return _history_figure(
        records, algorithms, "fitness_history", "fitness (Eq 10)",
        f"{what}, per generation\n({scene_label(config)})", caption)


def _penalty_text() -> str:
    """The penalised cost the sweeps use (:class:`PenaltyWeights`' defaults), in words."""
    from dataclasses import astuple

    from ..planning.problem import PenaltyWeights

    weights = set(astuple(PenaltyWeights()))
    if len(weights) == 1:
        return f"fitness + {weights.pop():g} x violations"
    return "fitness + weighted violations"


def flight_time_figure(records, algorithms: Sequence[str], config):
    """Figure 4: each UAV's flight time per generation (run 0)."""
    if config.protocol == "paper":
        title, caption = ("Flight time of each UAV after the time adjustment",
                          "t_i = A_i / v_i (A_i: the path up to the arrival sphere) with"
                          " the speeds after Eqs 18-20.")
    else:
        title, caption = ("Flight time of each UAV at its on-time speed",
                          ("t_i = A_i / v_i (A_i: the path up to the arrival sphere), v_i the"
                           " on-time speed clipped to the limits."))
    return _history_figure(records, algorithms, "time_history", "flight time (s)",
                           f"{title}, per generation\n({scene_label(config)})", caption)


# --------------------------------------------------------------------------- the paths


def add_key(ax, n_uavs: int, *, markers: bool = True, clearance: bool = False,
            failed: bool = False, names: Sequence[str] | None = None):
    """Turn ``ax`` (a row of its own above the panels) into the figure's key: a line per
    UAV in its colour and, with ``markers``, the start (o) and goal slot (*) markers (and
    ``failed``: the cross where a UAV failed); with ``clearance``, the ``H_min`` line of
    the clearance panels. Returns the legend."""
    from matplotlib.lines import Line2D

    names = [f"UAV {u + 1}" for u in range(n_uavs)] if names is None else list(names)
    handles = [Line2D([], [], color=uav_colour(u), lw=2, label=names[u])
               for u in range(n_uavs)]
    grey = {"color": "0.6", "markeredgecolor": "black", "linestyle": "none"}
    if markers:
        handles += [Line2D([], [], marker="o", markersize=7, label="start", **grey),
                    Line2D([], [], marker="*", markersize=13, label="goal slot", **grey)]
    if failed:
        handles.append(Line2D([], [], marker="X", markersize=10, label="failed here", **grey))
    if clearance:
        handles.append(Line2D([], [], color="black", ls="--", lw=1,
                              label="H_min (Eq 6)"))
    ax.axis("off")
    return ax.legend(handles=handles, loc="center", ncols=len(handles), fontsize=9,
                     frameon=False)


def _terrain_grid(scenario, n: int = 80):
    lo, hi = scenario.lower, scenario.upper
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
    return gx, gy, scenario.terrain.height(gx, gy)


def _failed_mask(failed, n: int) -> np.ndarray:
    return np.zeros(n, dtype=bool) if failed is None else np.asarray(failed, dtype=bool)


def plot_paths(ax, scenario, paths: np.ndarray, title: str,
               failed: Sequence[bool] | None = None) -> None:
    """Draw ``paths`` ``(U, P, 3)`` over ``scenario``'s terrain on a 3D axis: terrain in
    greys below, each UAV's line, start (o) and goal slot (*) in its colour on top, and a
    cross (X) at the end of the paths flagged in ``failed``."""
    lo, hi = scenario.lower, scenario.upper
    gx, gy, gz = _terrain_grid(scenario, 60)
    ax.computed_zorder = False  # lines and markers over the surface, never hidden by it
    ax.plot_surface(gx, gy, gz, cmap=TERRAIN_CMAP, vmin=lo[2] - 0.3 * (hi[2] - lo[2]),
                    vmax=hi[2], alpha=0.4, linewidth=0, antialiased=False, zorder=1)
    failed = _failed_mask(failed, len(paths))
    for u, p in enumerate(paths):
        c = uav_colour(u)
        ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=2, color=c, label=f"UAV {u + 1}", zorder=3,
                gid=f"path {u}")
        ax.scatter(*p[0], marker="o", s=40, color=c, depthshade=False, zorder=4,
                   gid=f"start {u}", **_EDGE)
        ax.scatter(*scenario.goals[u], marker="*", s=200, color=c, depthshade=False,
                   zorder=4, gid=f"goal {u}", **_EDGE)
        if failed[u]:
            ax.scatter(*p[-1], marker="X", s=150, color=c, depthshade=False, zorder=5,
                       gid=f"failed {u}", **_EDGE)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")


def plot_top_view(ax, scenario, paths: np.ndarray, title: str = "",
                  failed: Sequence[bool] | None = None) -> None:
    """Draw ``paths`` ``(U, P, 3)`` from above over the terrain's contour lines (heights
    labelled), waypoints as dots, in the UAVs' colours."""
    lo, hi = scenario.lower, scenario.upper
    gx, gy, gz = _terrain_grid(scenario)
    levels = np.arange(np.floor(gz.min() / 10) * 10, gz.max() + 10, 10)
    ax.contourf(gx, gy, gz, levels=levels, cmap=TERRAIN_CMAP, alpha=0.45,
                vmin=levels[0] - 0.3 * (levels[-1] - levels[0]))
    lines = ax.contour(gx, gy, gz, levels=levels, colors="0.35", linewidths=0.5)
    ax.clabel(lines, fontsize=7, fmt="%d")
    failed = _failed_mask(failed, len(paths))
    for u, p in enumerate(paths):
        c = uav_colour(u)
        ax.plot(p[:, 0], p[:, 1], lw=2, color=c, marker="." if len(p) < 20 else None,
                markersize=5, zorder=3, gid=f"path {u}")
        ax.scatter(*p[0, :2], marker="o", s=40, color=c, zorder=4, gid=f"start {u}", **_EDGE)
        ax.scatter(*scenario.goals[u, :2], marker="*", s=200, color=c, zorder=4,
                   gid=f"goal {u}", **_EDGE)
        if failed[u]:
            ax.scatter(*p[-1, :2], marker="X", s=150, color=c, zorder=5, gid=f"failed {u}",
                       **_EDGE)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(title or "top view (terrain contours every 10 m)", fontsize=10)


def clearance_profile(scenario, path: np.ndarray, n: int = 400):
    """``(distance flown, height above the terrain)`` at ``n`` points evenly spaced along
    the polyline ``path`` ``(P, 3)``."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=-1)
    path = path[np.concatenate([[True], seg > 0])]  # a flown trail repeats its last point
    along = np.concatenate([[0.0], np.cumsum(seg[seg > 0])])
    s = np.linspace(0.0, along[-1], n)
    x, y, z = (np.interp(s, along, path[:, k]) for k in range(3))
    return s, z - scenario.terrain.height(x, y)


def plot_clearance(ax, scenario, paths: np.ndarray) -> None:
    """Each path's height above the terrain along the distance flown, in the UAVs'
    colours, with the minimum ``H_min`` (dashed) and the band below it shaded."""
    h_min = scenario.limits.min_height
    lows = []
    for u, p in enumerate(paths):
        s, clear = clearance_profile(scenario, np.asarray(p))
        ax.plot(s, clear, lw=1.6, color=uav_colour(u), gid=f"clearance {u}")
        lows.append(clear.min())
    ax.axhline(h_min, color="black", ls="--", lw=1)
    bottom = min(0.0, *lows) - 2
    ax.axhspan(bottom, h_min, color="tab:red", alpha=0.08, lw=0)
    ax.set_ylim(bottom=bottom)
    ax.set_xlabel("distance flown")
    ax.set_ylabel("height above terrain")
    ax.set_title("clearance: lowest " + ", ".join(f"{v:.1f}" for v in lows), fontsize=10)
    ax.grid(alpha=0.3)


def path_rows_figure(scenario, rows: Sequence[tuple[np.ndarray, str]], title: str,
                     failed: Sequence[Sequence[bool]] | None = None,
                     names: Sequence[str] | None = None):
    """A figure of one row per ``(paths, title)`` in ``rows`` over ``scenario``: the 3D
    view, the top view and the clearance, under one key (the UAVs called ``names``,
    default ``UAV 1``, ...); ``failed[k]`` flags the UAVs of row ``k`` that failed (a
    cross where they ended)."""
    plt = _plt()
    n = max(len(rows), 1)
    fig = plt.figure(figsize=(16, 4.6 * n + 1.0), layout="constrained")
    grid = fig.add_gridspec(n + 1, 3, width_ratios=(1.15, 1, 1.1),
                            height_ratios=(0.08, *([1] * n)))
    any_failed = False
    for k, (paths, name) in enumerate(rows):
        flags = None if failed is None else failed[k]
        any_failed = any_failed or bool(flags is not None and np.any(flags))
        plot_paths(fig.add_subplot(grid[k + 1, 0], projection="3d"), scenario, paths, name,
                   failed=flags)
        plot_top_view(fig.add_subplot(grid[k + 1, 1]), scenario, paths, failed=flags)
        plot_clearance(fig.add_subplot(grid[k + 1, 2]), scenario, paths)
    add_key(fig.add_subplot(grid[0, :]), scenario.n_uavs, clearance=True, failed=any_failed,
            names=names)
    fig.suptitle(title)
    return fig


def paths_figure(records, algorithms: Sequence[str], scenario, config):
    """Figure 5: run 0's planned paths, one row per algorithm (3D, top, clearance)."""
    rows = []
    for alg in algorithms:
        rec = _first_with(records, alg, "paths")
        if rec is None:
            continue
        times = ", ".join(f"{t:.1f}" for t in rec["flight_times"])
        state = "feasible" if rec["feasible"] else (
            f"infeasible (violation {sum(rec['violations']):.3g})")
        rows.append((np.asarray(rec["paths"]),
                     f"{_NAMES.get(alg, alg)}: flight times {times} s\n{state}"))
    return path_rows_figure(scenario, rows, f"Planned paths ({scene_label(config)})")


def boxplot_figure(records, algorithms: Sequence[str], config):
    """Figure 6: box plots over all runs of the flight-time error and spread."""
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.6), layout="constrained")
    counts = [sum(r["algorithm"] == x for r in records) for x in algorithms]
    labels = [_NAMES.get(x, x) for x in algorithms]
    if len(set(counts)) > 1:  # an unfinished sweep: say each box's size
        labels = [f"{lab}\n({c} runs)" for lab, c in zip(labels, counts, strict=True)]
    runs = f"{counts[0]} runs" if len(set(counts)) == 1 else f"{min(counts)}-{max(counts)} runs"
    err = [[r["flight_time_error"] for r in records if r["algorithm"] == x] for x in algorithms]
    spread = [[r["arrival_spread"] for r in records if r["algorithm"] == x] for x in algorithms]
    a.boxplot(err, tick_labels=labels)
    a.set_title("(a) mean flight-time error between UAVs")
    a.set_ylabel("seconds")
    b.boxplot(spread, tick_labels=labels)
    b.set_title("(b) flight-time spread (max - min)")
    b.set_ylabel("seconds")
    for ax in (a, b):
        ax.grid(alpha=0.3, axis="y")
        ax.tick_params(axis="x", labelrotation=20)
    fig.suptitle(f"Over {runs} (seed {config.seed}; {protocol_label(config)})")
    return fig


def _first_with(records, algorithm: str, key: str) -> dict[str, Any] | None:
    """The record of ``algorithm`` with ``key`` of the lowest run (run 0 keeps them)."""
    found = [r for r in records if r["algorithm"] == algorithm and key in r]
    return min(found, key=lambda r: r["run"]) if found else None


FIGURES = ("fig3_fitness.png", "fig4_flight_time.png", "fig5_paths.png", "fig6_boxplots.png")


def write_figures(
    records: list[dict[str, Any]], config, out: Path, names: tuple[str, ...] = FIGURES
) -> dict[str, Path]:
    """Write the figures ``names`` (default: Figures 3-6) into ``out``; returns their paths."""
    out = Path(out)
    unknown = set(names) - set(FIGURES)
    if unknown:
        raise ValueError(f"unknown figure(s) {sorted(unknown)}; choose from {FIGURES}")
    algorithms = [a for a in config.algorithms if any(r["algorithm"] == a for r in records)]

    def paths(_records, _algorithms, _config):
        return paths_figure(_records, _algorithms, config.scenario_of(0), _config)

    makers = {"fig3_fitness.png": fitness_figure, "fig4_flight_time.png": flight_time_figure,
              "fig5_paths.png": paths, "fig6_boxplots.png": boxplot_figure}
    plt = _plt()
    written = {}
    for name in names:
        fig = makers[name](records, algorithms, config)
        fig.savefig(out / name, dpi=100 if name == "fig5_paths.png" else 120)
        plt.close(fig)
        written[name] = out / name
    return written
