"""A real digital elevation model as the terrain (the ``dem`` task).

The data: matplotlib's bundled sample ``jacksboro_fault_dem.npz``, a 344 x 403 grid of
elevations (236-1076 m) at 3 arc-seconds over the Jacksboro fault, a ridge in
north-eastern Tennessee (longitude -84.41 to -84.08, latitude 36.45 to 36.73), the grid
matplotlib's own shading examples use. It is read at runtime through
``matplotlib.cbook.get_sample_data`` (matplotlib is the ``plot`` extra; this package
imports it only when a DEM terrain is first drawn, and says which extra to install when
it is missing).

Each episode (:meth:`DEMConfig.sample`) takes a random square sub-window of
``window x window`` nodes, in one of its 8 orientations (4 rotations, mirrored or not),
scales its elevations so that its lowest node lies at 0 and its highest at the relief,
and spreads its nodes evenly over the box's ``[lower, upper]`` in x and y (the grid's
cells are taken as square; 3 arc-seconds are about 92 m north-south and 74 m east-west
there). The terrain's height is then the bilinear interpolation of those nodes
(:func:`.kernels.grid_height`), read by the env's kernels and the planners' path cost
alike. The relief is the largest of ``relief_range`` that keeps every start and goal slot
at least ``min_height`` above the terrain within ``keep_clear_radius`` (the terrain is
linear in it); a sub-window that allows less than ``relief_range[0]`` is drawn again, as
a peak is for Gaussian terrains.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .terrain import Terrain, _clear_probes, check_draw_settings
from .validation import finite_range, integer

__all__ = ["DEM_SAMPLE", "DEMConfig", "load_dem"]

#: The file of matplotlib's sample data the ``dem`` task reads.
DEM_SAMPLE = "jacksboro_fault_dem.npz"


@functools.lru_cache(maxsize=1)
def load_dem(name: str = DEM_SAMPLE) -> np.ndarray:
    """The elevation grid ``(ny, nx)`` of matplotlib's sample ``name`` in metres
    (read-only, read once per process).

    :raises ImportError: matplotlib is missing; the message names the extra.
    """
    try:
        from matplotlib import cbook
    except ImportError as exc:
        raise ImportError(f"the dem task reads matplotlib's sample data {name}, and"
                          f" matplotlib is not installed ({exc}): pip install"
                          " 'uav-timewindow[plot]'") from None
    data = cbook.get_sample_data(name)  # an NpzFile for a .npz
    try:
        elevation = np.array(data["elevation"], dtype=np.float64)
    finally:
        close = getattr(data, "close", None)
        if close is not None:
            close()
    elevation.setflags(write=False)
    return elevation


@dataclass(frozen=True)
class DEMConfig:
    """How DEM terrains are drawn (see the module docstring); a
    :class:`~uav_timewindow_env.ScenarioConfig` ``terrain`` like a
    :class:`~uav_timewindow_env.TerrainConfig`.

    :param source: the sample file of matplotlib the elevations come from.
    :param window: nodes per side of the square sub-window (>= 2).
    :param relief_range: ``(lo, hi)``: the height its highest node is scaled to (its lowest
        lies at 0) is ``hi``, or less where the starts and slots need it, down to ``lo``.
    :param margin: as :class:`~uav_timewindow_env.TerrainConfig`'s: drawn starts keep half
        of it from the box's sides.
    :param keep_clear_radius: around every start and goal slot, within this horizontal
        radius, the terrain must stay at least ``min_height`` below the point (else the
        sub-window is drawn again).
    :param max_tries: sub-windows drawn before giving up with an error.
    """

    source: str = DEM_SAMPLE
    window: int = 64
    relief_range: tuple[float, float] = (25.0, 50.0)
    margin: float = 10.0
    keep_clear_radius: float = 8.0
    max_tries: int = 200

    def __post_init__(self) -> None:
        if not isinstance(self.source, str) or not self.source.endswith(".npz"):
            raise ValueError(f"source must name a .npz sample file, got {self.source!r}")
        integer("window", self.window, 2)
        if finite_range("relief_range", self.relief_range)[0] <= 0:
            raise ValueError(f"relief_range must be > 0, got {self.relief_range}")
        check_draw_settings(self.margin, self.keep_clear_radius, self.max_tries)

    def sample(
        self,
        rng: np.random.Generator,
        lower: np.ndarray,
        upper: np.ndarray,
        keep_clear: np.ndarray,
        min_height: float,
    ) -> Terrain:
        """Draw a DEM terrain clear of the points ``keep_clear`` ``(K, 3)``. Each try
        draws, in order, the sub-window's first row and column and its orientation.

        :raises ValueError: ``window`` is larger than the grid.
        :raises RuntimeError: no sub-window in ``max_tries`` tries is clear at the lowest
            relief.
        """
        lo, hi = (float(v) for v in self.relief_range)
        elevation = load_dem(self.source)
        ny, nx = elevation.shape
        w = self.window
        if w > min(ny, nx):
            raise ValueError(f"window={w} is larger than the {ny} x {nx} grid of"
                             f" {self.source}")
        probes = _clear_probes(keep_clear, self.keep_clear_radius)
        px = probes[..., 0].reshape(-1)
        py = probes[..., 1].reshape(-1)
        ceiling = np.repeat(keep_clear[:, 2] - min_height, probes.shape[1])
        spacing = (upper[:2] - lower[:2]) / (w - 1)
        for _ in range(self.max_tries):
            row = int(rng.integers(0, ny - w + 1))
            col = int(rng.integers(0, nx - w + 1))
            turn = int(rng.integers(8))
            sub = np.rot90(elevation[row:row + w, col:col + w], turn % 4)
            if turn >= 4:
                sub = sub[:, ::-1]
            low, high = float(sub.min()), float(sub.max())
            unit = (sub - low) / max(high - low, 1e-12)  # the relief 1
            place = {"grid_origin": (float(lower[0]), float(lower[1])),
                     "grid_spacing": (float(spacing[0]), float(spacing[1]))}
            shape = Terrain(base_height=0.0, peaks=np.zeros((0, 5)), grid=unit, **place)
            at = shape.height(px, py)
            allowed = np.where(at > 0, ceiling / np.where(at > 0, at, 1.0), np.inf).min()
            relief = min(hi, allowed * (1.0 - 1e-9))  # a margin for the rounding
            if not relief >= lo:
                continue
            terrain = Terrain(base_height=0.0, peaks=np.zeros((0, 5)), grid=unit * relief,
                              **place)
            if (terrain.height(px, py) <= ceiling).all():
                return terrain
        raise RuntimeError(
            f"could not draw a sub-window of {self.source} (window={w}) clear of the starts"
            f" and goals at relief_range[0]={lo:g} in max_tries={self.max_tries} tries;"
            f" lower relief_range or keep_clear_radius={self.keep_clear_radius}, or raise"
            " the starts")
