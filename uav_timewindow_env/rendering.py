"""Rendering with matplotlib (imported lazily; install the ``plot`` extra).

:class:`Renderer` draws the terrain surface (in greys, so that every UAV's colour stands
out), the paths flown so far, each UAV's start (o), goal slot (*), current position (^)
and, where it failed (crashed, collided or left the box), a cross (X), all in that UAV's
colour (:func:`uav_colour`, shared with the planners' figures), with a legend that names
every UAV and its status; it returns ``(H, W, 3)`` uint8 frames. :func:`save_gif` writes
frames as an animated GIF with Pillow (a matplotlib dependency).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .core import ARRIVED, COLLIDED, CRASHED, FLYING, OUT_OF_BOUNDS, STATUS_NAMES, TIMEOUT
from .scenario import Scenario

__all__ = ["FAILED_STATUSES", "TERRAIN_CMAP", "UAV_COLOURS", "Renderer", "require_matplotlib",
           "save_gif", "status_counts", "uav_colour"]

#: The UAVs' colours, by index (matplotlib's tab10; repeats after ten UAVs).
UAV_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
               "tab:pink", "tab:gray", "tab:olive", "tab:cyan")
#: The terrain's colour map: greys, against which every colour of UAV_COLOURS shows.
TERRAIN_CMAP = "Greys"
#: Statuses drawn as a failure (a cross where the UAV ended).
FAILED_STATUSES = (CRASHED, COLLIDED, OUT_OF_BOUNDS)


def uav_colour(i: int) -> str:
    """The colour of UAV ``i`` in every figure and frame."""
    return UAV_COLOURS[i % len(UAV_COLOURS)]


def status_counts(status: np.ndarray) -> str:
    """The frame title's count of the UAVs by status: ``arrived A   flying F   timed out
    T   failed X`` (failed: :data:`FAILED_STATUSES`; a UAV that ran out of time is not
    flying)."""
    status = np.asarray(status)
    arrived = int(np.sum(status == ARRIVED))
    flying = int(np.sum(status == FLYING))
    timed_out = int(np.sum(status == TIMEOUT))
    failed = int(np.sum(np.isin(status, FAILED_STATUSES)))
    return f"arrived {arrived}   flying {flying}   timed out {timed_out}   failed {failed}"


def _import_matplotlib():
    """Import and return ``matplotlib`` (never ``pyplot``), or say which extra to install."""
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ImportError(
            "rendering needs matplotlib: pip install 'uav-timewindow[plot]'"
        ) from exc
    return matplotlib


def require_matplotlib():
    """Import and return ``matplotlib.pyplot``, or say which extra to install. The
    backend stays the one the user chose (matplotlib falls back to a non-interactive one
    where there is no display); nothing here calls ``matplotlib.use``."""
    _import_matplotlib()
    import matplotlib.pyplot as plt

    return plt


class Renderer:
    """Draws a scenario and its trails; reuses one figure and redraws only the terrain
    when the scenario changes.

    Off-screen (``rgb_array``) it draws on its own :class:`matplotlib.figure.Figure` with
    an Agg canvas: no ``pyplot``, no change to the user's backend or figures. Only a
    window (``human``) goes through ``pyplot``, in interactive mode, on the user's backend.

    :param interactive: open a window (``human`` mode) instead of drawing off-screen.
    :param size: figure size in pixels ``(width, height)``.
    """

    def __init__(self, interactive: bool = False, size: tuple[int, int] = (800, 520)):
        _import_matplotlib()
        self.interactive = interactive
        dpi = 100
        figsize = (size[0] / dpi, size[1] / dpi)
        if interactive:
            self._plt = require_matplotlib()
            self._plt.ion()
            self.fig = self._plt.figure(figsize=figsize, dpi=dpi)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self._plt = None
            self.fig = Figure(figsize=figsize, dpi=dpi)
            FigureCanvasAgg(self.fig)
        # the 3D view on the left, the legend in the column on the right; paths and
        # markers drawn above the terrain (computed_zorder off), so none hides behind it
        self.ax = self.fig.add_axes((0.0, 0.05, 0.72, 0.86), projection="3d",
                                    computed_zorder=False)
        self._scenario: Scenario | None = None
        self._names: list[str] = []
        self._lines: list = []
        self._heads = None
        self._failed: list = []
        self._legend = None

    def _setup(self, scenario: Scenario, names: Sequence[str]) -> None:
        from matplotlib.lines import Line2D

        ax = self.ax
        ax.clear()
        self._failed = []
        lo, hi = scenario.lower, scenario.upper
        gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 50), np.linspace(lo[1], hi[1], 50))
        gz = scenario.terrain.height(gx, gy)
        ax.plot_surface(gx, gy, gz, cmap=TERRAIN_CMAP, vmin=lo[2] - 0.3 * (hi[2] - lo[2]),
                        vmax=hi[2], alpha=0.45, linewidth=0, antialiased=False, zorder=1)
        n = scenario.n_uavs
        colours = [uav_colour(i) for i in range(n)]
        self._lines = [ax.plot([], [], [], color=colours[i], lw=2.2, label=names[i],
                               zorder=3, gid=f"path {i}")[0] for i in range(n)]
        for i in range(n):  # one artist per marker: its colour stays its UAV's
            ax.scatter(*scenario.starts[i], color=colours[i], marker="o", s=45,
                       edgecolors="black", linewidths=0.6, depthshade=False, zorder=4,
                       gid=f"start {i}")
            ax.scatter(*scenario.goals[i], color=colours[i], marker="*", s=220,
                       edgecolors="black", linewidths=0.6, depthshade=False, zorder=4,
                       gid=f"goal {i}")
        self._heads = ax.scatter(*scenario.starts.T, c=colours, marker="^", s=60,
                                 edgecolors="black", linewidths=0.6, depthshade=False,
                                 zorder=5, gid="now")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
        grey = {"color": "0.55", "markeredgecolor": "black", "linestyle": "none"}
        self._keys = [Line2D([], [], marker="o", markersize=7, label="start", **grey),
                      Line2D([], [], marker="*", markersize=13, label="goal slot", **grey),
                      Line2D([], [], marker="^", markersize=8, label="now", **grey),
                      Line2D([], [], marker="X", markersize=10, label="failed here", **grey)]
        self._scenario = scenario
        self._names = list(names)

    def draw(self, scenario: Scenario, trails: np.ndarray, status: np.ndarray,
             names: Sequence[str] | None = None,
             arrival_times: np.ndarray | None = None) -> np.ndarray:
        """Draw and return the frame.

        :param trails: ``(T, U, 3)`` positions so far.
        :param status: ``(U,)`` status codes (the legend gives each UAV's, the title
            counts them, :func:`status_counts`; a failed UAV gets a cross where it ended).
        :param names: the UAVs' names in the legend (default ``uav_0``, ``uav_1``, ...).
        :param arrival_times: ``(U,)`` arrival times (NaN: not arrived), shown in the
            legend.
        """
        names = [f"uav_{i}" for i in range(scenario.n_uavs)] if names is None else names
        if self._scenario is not scenario or list(names) != self._names:
            self._setup(scenario, names)
        for i, line in enumerate(self._lines):
            line.set_data_3d(trails[:, i, 0], trails[:, i, 1], trails[:, i, 2])
        last = trails[-1]
        self._heads._offsets3d = (last[:, 0], last[:, 1], last[:, 2])
        failed = np.flatnonzero(np.isin(status, FAILED_STATUSES))
        for cross in self._failed:
            cross.remove()
        self._failed = [self.ax.scatter(*last[i], color=uav_colour(i), marker="X", s=170,
                                        edgecolors="black", linewidths=0.8,
                                        depthshade=False, zorder=6, gid=f"failed {i}")
                        for i in failed]
        labels = []
        for i, name in enumerate(self._names):
            text = f"{name}: {STATUS_NAMES[int(status[i])]}"
            if arrival_times is not None and np.isfinite(arrival_times[i]):
                text += f" at {arrival_times[i]:.1f} s"
            labels.append(text)
        if self._legend is not None:
            self._legend.remove()
        self._legend = self.fig.legend(
            [*self._lines, *self._keys], [*labels, *(k.get_label() for k in self._keys)],
            loc="center left", bbox_to_anchor=(0.71, 0.5), fontsize=9, frameon=False)
        t = (trails.shape[0] - 1) * scenario.dt
        w = scenario.windows
        window = (f"   arrival window {w[0, 0]:.1f}-{w[0, 1]:.1f} s" if np.all(w == w[0]) else "")
        self.ax.set_title(f"t = {t:.1f} s{window}\n{status_counts(status)}", fontsize=10)
        self.fig.canvas.draw()
        if self.interactive:
            self.fig.canvas.flush_events()
        rgba = np.asarray(self.fig.canvas.buffer_rgba())
        return np.ascontiguousarray(rgba[..., :3])

    def close(self) -> None:
        if self._plt is not None:  # a window; an off-screen figure needs no closing
            self._plt.close(self.fig)


def save_gif(frames: Sequence[np.ndarray], path: str | Path, fps: int = 10) -> Path:
    """Write ``(H, W, 3)`` uint8 frames as an animated GIF."""
    if not frames:
        raise ValueError("save_gif needs at least one frame")
    try:
        from PIL import Image
    except ImportError as exc:  # pragma: no cover
        raise ImportError("writing GIFs needs Pillow: pip install 'uav-timewindow[plot]'") from exc
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0
    )
    return path
