"""The paper's Figures 3-6 from a sweep's records (matplotlib, imported lazily).

- ``fig3_fitness.png``: fitness (Eq 10) of each UAV's best path per generation, one panel
  per algorithm (run 0);
- ``fig4_flight_time.png``: each UAV's flight time per generation after the time
  adjustment, one panel per algorithm (run 0);
- ``fig5_paths.png``: the planned paths of run 0 in 3D over its terrain, one panel per
  algorithm;
- ``fig6_boxplots.png``: box plots over all runs of (a) the flight-time error and (b) the
  arrival spread ``max - min``, per algorithm.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FIGURES", "plot_paths", "write_figures"]

_NAMES = {"gwo": "GWO", "wpa": "WPA (paper's GWO)", "pso": "PSO", "afsa": "AFSA (AFO)",
          "ga": "GA"}


def _plt():
    from uav_timewindow_env.rendering import require_matplotlib

    return require_matplotlib()


def _curves(records, algorithms, key: str, ylabel: str, title: str, path: Path) -> Path:
    plt = _plt()
    n = len(algorithms)
    cols = min(n, 3)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.3 * rows), squeeze=False,
                             constrained_layout=True)
    for ax, alg in zip(axes.flat, algorithms, strict=False):
        rec = next((r for r in records if r["algorithm"] == alg and key in r), None)
        if rec is None:
            ax.set_visible(False)
            continue
        hist = np.asarray(rec[key])
        gens = np.arange(1, hist.shape[0] + 1)
        for u in range(hist.shape[1]):
            ax.plot(gens, hist[:, u], lw=1.5, label=f"UAV {u + 1}")
        ax.set_title(_NAMES.get(alg, alg))
        ax.set_xlabel("generation")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_paths(ax, scenario, paths: np.ndarray, title: str) -> None:
    """Draw ``paths`` ``(U, P, 3)`` over ``scenario``'s terrain on a 3D axis."""
    lo, hi = scenario.lower, scenario.upper
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 60), np.linspace(lo[1], hi[1], 60))
    ax.plot_surface(gx, gy, scenario.terrain.height(gx, gy), cmap="terrain", alpha=0.5,
                    linewidth=0, antialiased=False)
    for u, p in enumerate(paths):
        ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=2, label=f"UAV {u + 1}")
        ax.scatter(*p[0], marker="o", s=20)
        ax.scatter(*p[-1], marker="*", s=60)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_title(title)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")


def _paths(records, algorithms, config, path: Path) -> Path:
    plt = _plt()
    scenario = config.scenario_of(0)
    n = len(algorithms)
    cols = min(n, 3)
    rows = int(np.ceil(n / cols))
    fig = plt.figure(figsize=(5 * cols, 4.5 * rows), constrained_layout=True)
    for k, alg in enumerate(algorithms):
        rec = next((r for r in records if r["algorithm"] == alg and "paths" in r), None)
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        if rec is None:
            ax.set_visible(False)
            continue
        times = ", ".join(f"{t:.1f}" for t in rec["flight_times"])
        plot_paths(ax, scenario, np.asarray(rec["paths"]),
                   f"{_NAMES.get(alg, alg)}\nflight times {times} s")
    fig.axes[0].legend(fontsize=8, loc="upper left")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _boxplots(records, algorithms, path: Path) -> Path:
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    labels = [_NAMES.get(x, x) for x in algorithms]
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
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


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
    makers = {
        "fig3_fitness.png": lambda p: _curves(
            records, algorithms, "fitness_history", "fitness (Eq 10)",
            "Fitness of each UAV's best path (run 0)", p),
        "fig4_flight_time.png": lambda p: _curves(
            records, algorithms, "time_history", "flight time (s)",
            "Flight time of each UAV after the time adjustment (run 0)", p),
        "fig5_paths.png": lambda p: _paths(records, algorithms, config, p),
        "fig6_boxplots.png": lambda p: _boxplots(records, algorithms, p),
    }
    return {name: makers[name](out / name) for name in names}
