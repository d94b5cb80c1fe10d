"""Mountain terrain: Eq 1 of the paper (evaluated by a compiled kernel), and random terrains.

The paper prints Eq 1 as

    z(x, y) = h0 + sum_j h_j * exp(-[k_x (x - x_j) / x_j]^2 - [k_y (y - y_j) / y_j])

which divides by the peak's own coordinate and lacks the square on the y term; both are
misprints of the usual Gaussian-hill model that the paper cites. We implement the usual
form, with one spread per axis and peak:

    z(x, y) = h0 + sum_j h_j * exp(-((x - x_j) / sx_j)^2 - ((y - y_j) / sy_j)^2)

(the paper's ``k / x_j`` becomes ``1 / sx_j``).

A terrain may also hold an elevation grid (a digital elevation model, the ``dem`` task:
:mod:`.dem`), added to Eq 1 by bilinear interpolation between its nodes
(:func:`.kernels.grid_height`); every kernel that reads the terrain reads both.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from . import kernels
from .validation import finite, finite_range, integer, non_negative

__all__ = ["MAX_PEAKS", "MAX_TRIES", "PeakPlacementError", "Terrain", "TerrainConfig",
           "grid_block", "terrain_height"]


class PeakPlacementError(RuntimeError):
    """A drawn terrain could not place one of its peaks clear of the starts and goals in
    ``max_tries`` draws: a matter of the draw (another draw of the starts and the
    terrain may succeed, which :meth:`ScenarioConfig.sample` tries), unlike a
    ``RuntimeError`` for a base height that no draw can fix."""

#: The most peaks a :class:`TerrainConfig` draws (a bound, so that a typo of a few digits is
#: an error, not an allocation of gigabytes).
MAX_PEAKS = 1000
#: The most draws a recipe may try before it gives up (terrain peaks, random starts): an
#: impossible recipe then ends in seconds with its error, never runs for hours.
MAX_TRIES = 1_000_000


def grid_block(grid: np.ndarray | None, origin=(0.0, 0.0), spacing=(1.0, 1.0)) -> np.ndarray:
    """The ``(1, 1 + ny, max(nx, 6))`` block the kernels read (:func:`.kernels.grid_height`)
    of the elevation grid ``grid`` ``(ny, nx)`` whose node ``(j, i)`` lies at ``origin +
    (i, j) * spacing``; for ``None`` the block of no grid, ``(1, 1, 6)`` zeros (its header
    says ``nx = 0``). Always a new writable array (the kernels take one type)."""
    if grid is None:
        return np.zeros((1, 1, kernels.GRID_HEADER))
    ny, nx = grid.shape
    block = np.zeros((1, 1 + ny, max(nx, kernels.GRID_HEADER)))
    block[0, 0, :kernels.GRID_HEADER] = (origin[0], origin[1], 1.0 / spacing[0],
                                         1.0 / spacing[1], nx, ny)
    block[0, 1:, :nx] = grid
    return block


def terrain_height(
    x: np.ndarray,
    y: np.ndarray,
    base: np.ndarray | float,
    peaks: np.ndarray,
    grids: np.ndarray | None = None,
) -> np.ndarray:
    """Height of one or many terrains at points ``(x, y)`` (Eq 1, usual form, plus an
    elevation grid where one is given).

    :param x: x coordinates, shape ``(..., M)`` broadcastable against the peaks' leading dims.
    :param y: y coordinates, same shape as ``x``.
    :param base: base height ``h0``, a float or shape ``(...)``.
    :param peaks: ``(..., P, 5)`` array of rows ``(x_j, y_j, h_j, sx_j, sy_j)``; the leading
        dims are the batch, matching ``x``'s leading dims.
    :param grids: ``(..., 1 + ny, C)`` grid blocks (:func:`grid_block`) with the same
        leading dims; ``None``: no grid.
    :returns: heights of shape ``(..., M)``.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    peaks = np.asarray(peaks, dtype=np.float64)
    base = np.asarray(base, dtype=np.float64)
    if x.shape != y.shape or x.ndim < 1:
        raise ValueError(f"x and y must have the same shape (..., M), got {x.shape}, {y.shape}")
    if peaks.ndim < 2 or peaks.shape[-1] != 5:
        raise ValueError(f"peaks must have shape (..., P, 5), got {peaks.shape}")
    m, p = x.shape[-1], peaks.shape[-2]
    grids = grid_block(None)[0] if grids is None else np.asarray(grids, dtype=np.float64)
    if x.ndim == 1 and peaks.ndim == 2 and base.ndim == 0 and grids.ndim == 2:  # one terrain
        out = np.empty((1, m))
        kernels.terrain_heights(_row(x), _row(y), _row(base), _row(peaks), _row(grids), out)
        return out[0]
    lead = np.broadcast_shapes(x.shape[:-1], peaks.shape[:-2], base.shape, grids.shape[:-2])
    out = np.empty((*lead, m))
    kernels.terrain_heights(
        _rows(x, lead, (m,)), _rows(y, lead, (m,)), _rows(base, lead, ()),
        _rows(peaks, lead, (p, 5)), _rows(grids, lead, grids.shape[-2:]),
        out.reshape(math.prod(lead), m),
    )
    return out


def _rows(a: np.ndarray, lead: tuple[int, ...], tail: tuple[int, ...]) -> np.ndarray:
    """``a`` broadcast to ``lead + tail`` and flattened over ``lead``, as a writable
    C-contiguous array (so that the kernel has one compiled specialisation)."""
    a = np.broadcast_to(a, (*lead, *tail)).reshape(math.prod(lead), *tail)
    return np.require(a, requirements=("C", "W"))


def _row(a: np.ndarray) -> np.ndarray:
    """``a`` with a leading axis of 1, writable and C-contiguous (see :func:`_rows`)."""
    if not (a.flags.c_contiguous and a.flags.writeable):
        a = np.array(a)
    return a[None]


def _frozen_array(value: object, name: str, shape_tail: tuple[int, ...]) -> np.ndarray:
    arr = np.array(value, dtype=np.float64)
    if arr.ndim != len(shape_tail) or any(
        want != -1 and have != want for have, want in zip(arr.shape, shape_tail, strict=True)
    ):
        raise ValueError(f"{name} must have shape {shape_tail} (-1: any), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Terrain:
    """A concrete terrain: base height and a set of Gaussian peaks, and optionally an
    elevation grid added to them.

    :param base_height: ``h0`` of Eq 1.
    :param peaks: ``(P, 5)`` rows ``(x_j, y_j, h_j, sx_j, sy_j)``: centre, height (>= 0) and
        the spread along x and y (> 0). ``P`` may be 0 (flat ground).
    :param grid: ``(ny, nx)`` finite heights at the nodes ``grid_origin + (i, j) *
        grid_spacing`` (node ``(j, i)``; both counts >= 2), interpolated bilinearly between
        them and clamped to the grid's edge outside it; ``None``: no grid.
    :param grid_origin: ``(x0, y0)`` the grid's node ``(0, 0)``.
    :param grid_spacing: ``(dx, dy)`` > 0 between nodes.
    """

    base_height: float
    peaks: np.ndarray
    grid: np.ndarray | None = None
    grid_origin: tuple[float, float] = (0.0, 0.0)
    grid_spacing: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        # one kernel pass when all is well (a reset draws a new terrain); else the checks
        # one by one, raising the first that fails
        if not self._fast():
            self._checked_init()
        self._set_grid()

    def _set_grid(self) -> None:
        """Check and freeze the elevation grid and make its kernel block."""
        if self.grid is None:
            object.__setattr__(self, "_kernel_grid", grid_block(None))
            return
        grid = _frozen_array(self.grid, "grid", (-1, -1))
        if min(grid.shape) < 2:
            raise ValueError(f"grid must have at least 2 x 2 nodes, got shape {grid.shape}")
        origin = _frozen_array(self.grid_origin, "grid_origin", (2,))
        spacing = _frozen_array(self.grid_spacing, "grid_spacing", (2,))
        if (spacing <= 0).any():
            raise ValueError(f"grid_spacing must be > 0, got {spacing.tolist()}")
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "grid_origin", (float(origin[0]), float(origin[1])))
        object.__setattr__(self, "grid_spacing", (float(spacing[0]), float(spacing[1])))
        object.__setattr__(self, "_kernel_grid", grid_block(grid, origin, spacing))

    def _fast(self) -> bool:
        """Convert and check the fields in one pass (:func:`.kernels.peaks_fit`);
        ``False``, with nothing set, when that fails."""
        if not isinstance(self.base_height, (int, float, np.number)):
            return False
        base = float(self.base_height)
        try:
            peaks = np.array(self.peaks, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            return False
        if not (peaks.ndim == 2 and peaks.shape[1] == 5 and kernels.peaks_fit(base, peaks)):
            return False
        kernel_peaks = np.array(peaks)[None]
        peaks.setflags(write=False)
        object.__setattr__(self, "base_height", base)
        object.__setattr__(self, "peaks", peaks)
        object.__setattr__(self, "_kernel_peaks", kernel_peaks)
        object.__setattr__(self, "_kernel_base", np.full(1, base))
        return True

    def _checked_init(self) -> None:
        """Every check in its order, raising the first that fails."""
        if not np.isfinite(self.base_height):
            raise ValueError(f"base_height must be finite, got {self.base_height}")
        object.__setattr__(self, "base_height", float(self.base_height))
        peaks = _frozen_array(self.peaks, "peaks", (-1, 5))
        if (peaks[:, 2] < 0).any():
            raise ValueError(f"peak heights must be >= 0, got {peaks[:, 2].tolist()}")
        if (peaks[:, 3:] <= 0).any():
            raise ValueError(f"peak spreads must be > 0, got {peaks[:, 3:].tolist()}")
        object.__setattr__(self, "peaks", peaks)
        self._set_kernel_arrays()

    def _set_kernel_arrays(self) -> None:
        # the peaks and base height as the height kernel reads them (writable, one batch
        # row); not fields: made with the Terrain and again when it is unpickled
        object.__setattr__(self, "_kernel_peaks", np.array(self.peaks)[None])
        object.__setattr__(self, "_kernel_base", np.full(1, self.base_height))

    def __getstate__(self) -> dict[str, object]:
        state: dict[str, object] = {"base_height": self.base_height, "peaks": self.peaks}
        if self.grid is not None:
            state.update(grid=self.grid, grid_origin=self.grid_origin,
                         grid_spacing=self.grid_spacing)
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        # also a Terrain pickled before the kernel arrays existed (its state: the fields);
        # the peaks read-only again (numpy's pickles drop the flag), as the kernel arrays
        # are a copy of them
        peaks = np.array(state["peaks"], dtype=np.float64)
        peaks.setflags(write=False)
        object.__setattr__(self, "base_height", state["base_height"])
        object.__setattr__(self, "peaks", peaks)
        self._set_kernel_arrays()
        object.__setattr__(self, "grid", state.get("grid"))
        object.__setattr__(self, "grid_origin", state.get("grid_origin", (0.0, 0.0)))
        object.__setattr__(self, "grid_spacing", state.get("grid_spacing", (1.0, 1.0)))
        self._set_grid()

    @property
    def n_peaks(self) -> int:
        return int(self.peaks.shape[0])

    def height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Terrain height at points of any shape (Eq 1)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if x.ndim == 1 and x.shape == y.shape:  # the common case, without broadcasting
            out = np.empty((1, x.shape[0]))
            kernels.terrain_heights(_row(x), _row(y), self._kernel_base, self._kernel_peaks,
                                    self._kernel_grid, out)
            return out[0]
        shape = np.broadcast_shapes(x.shape, y.shape)
        xf = np.broadcast_to(x, shape).reshape(-1)
        yf = np.broadcast_to(y, shape).reshape(-1)
        return terrain_height(xf, yf, self.base_height, self.peaks,
                              self._kernel_grid[0]).reshape(shape)

    @property
    def has_grid(self) -> bool:
        """Whether the terrain holds an elevation grid."""
        return self.grid is not None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Terrain):
            return NotImplemented
        if (self.grid is None) != (other.grid is None) or (self.grid is not None and not (
                np.array_equal(self.grid, other.grid) and self.grid_origin == other.grid_origin
                and self.grid_spacing == other.grid_spacing)):
            return False
        return self.base_height == other.base_height and np.array_equal(self.peaks, other.peaks)

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class TerrainConfig:
    """How random terrains are drawn (uniformly, from the episode's ``Generator``).

    :param n_peaks: number of peaks.
    :param base_height: ``h0``.
    :param height_range: range of peak heights ``h_j``.
    :param spread_range: range of the spreads ``sx_j``, ``sy_j`` (drawn independently).
    :param margin: peak centres are drawn in the box shrunk by this margin on each side.
    :param keep_clear_radius: around every start and goal slot, within this horizontal
        radius, the terrain must stay at least ``min_height`` below the point (a peak that
        breaks this is redrawn).
    :param max_tries: draws allowed per peak before giving up with an error.
    """

    n_peaks: int = 6
    base_height: float = 0.0
    height_range: tuple[float, float] = (20.0, 60.0)
    spread_range: tuple[float, float] = (6.0, 14.0)
    margin: float = 10.0
    keep_clear_radius: float = 8.0
    max_tries: int = 200

    def __post_init__(self) -> None:
        integer("n_peaks", self.n_peaks, 0)
        if self.n_peaks > MAX_PEAKS:
            raise ValueError(f"n_peaks must be <= {MAX_PEAKS}, got {self.n_peaks}")
        heights = finite_range("height_range", self.height_range)
        spreads = finite_range("spread_range", self.spread_range)
        if heights[0] < 0:
            raise ValueError(f"height_range must be >= 0, got {self.height_range}")
        if spreads[0] <= 0:
            raise ValueError(f"spread_range must be > 0, got {self.spread_range}")
        finite("base_height", self.base_height)
        check_draw_settings(self.margin, self.keep_clear_radius, self.max_tries)

    def sample(
        self,
        rng: np.random.Generator,
        lower: np.ndarray,
        upper: np.ndarray,
        keep_clear: np.ndarray,
        min_height: float,
    ) -> Terrain:
        """Draw a terrain whose peaks stay clear of the points ``keep_clear`` ``(K, 3)``.

        Peaks are drawn one at a time; a peak is accepted when, with it, the terrain within
        ``keep_clear_radius`` of every point stays at least ``min_height`` below that point.

        :raises PeakPlacementError: when a peak cannot be placed in ``max_tries`` draws.
        """
        key = (keep_clear.shape, keep_clear.tobytes(), lower.tobytes(), upper.tobytes(),
               float(min_height))
        kept = self.__dict__.get("_kept_probes")  # not a field: this config's last inputs
        if kept is None or kept[0] != key:
            kept = (key, self._probes(lower, upper, keep_clear, min_height))
            object.__setattr__(self, "_kept_probes", kept)
        px, py, ceiling, box, ranges = kept[1]
        current = np.full(px.shape, self.base_height)
        peaks = np.empty((self.n_peaks, 5))
        used = np.zeros(1, dtype=np.int64)
        # Every try takes 5 uniform numbers in a fixed order: the centre's x and y, the
        # height, the two spreads. The kernel reads them from a block drawn ahead; the
        # generator is then set to where the tries actually used took it, so it ends
        # exactly where drawing them one by one would (Generator.uniform(lo, hi) is
        # lo + (hi - lo) * random(), the same double).
        bitgen = rng.bit_generator
        before = bitgen.state
        most = 5 * self.n_peaks * self.max_tries
        size = min(most, 5 * self.n_peaks * 4)
        while True:
            code = kernels.place_peaks(rng.random(size), box, ranges, self.max_tries, px, py,
                                       current, ceiling, peaks, used)
            if code != kernels.NEED_MORE or size == most:
                break
            bitgen.state = before
            current[:] = self.base_height
            size = min(most, 4 * size)
        bitgen.state = before
        rng.random(int(used[0]))
        if code != kernels.PLACED:
            raise PeakPlacementError(
                f"could not place peak {code + 1} of n_peaks={self.n_peaks} clear of the starts"
                f" and goals in max_tries={self.max_tries} draws; lower n_peaks,"
                f" height_range={self.height_range} or keep_clear_radius="
                f"{self.keep_clear_radius}"
            )
        return Terrain(base_height=self.base_height, peaks=peaks)

    def _probes(self, lower: np.ndarray, upper: np.ndarray, keep_clear: np.ndarray,
                min_height: float) -> tuple[np.ndarray, ...]:
        """What :meth:`sample`'s kernel reads besides the random numbers: the probe
        points' x and y, the ceiling at each, the centres' box and the height and spread
        ranges; kept on the instance for the next draw with the same inputs (the paper
        preset's every draw), which only reads them.

        :raises RuntimeError: the base height already breaks a ceiling.
        """
        probes = _clear_probes(keep_clear, self.keep_clear_radius)
        ceiling = np.repeat(keep_clear[:, 2] - min_height, probes.shape[1])
        if (self.base_height > ceiling).any():
            raise RuntimeError(
                f"terrain base_height={self.base_height} leaves less than min_height={min_height}"
                f" below a start or goal (lowest z {keep_clear[:, 2].min()})"
            )
        return (np.ascontiguousarray(probes[..., 0].reshape(-1)),
                np.ascontiguousarray(probes[..., 1].reshape(-1)), ceiling,
                np.array([lower[:2] + self.margin, upper[:2] - self.margin]),
                np.array([self.height_range, self.spread_range], dtype=np.float64))


def check_draw_settings(margin: float, keep_clear_radius: float, max_tries: int) -> None:
    """The settings every terrain recipe shares (:class:`TerrainConfig`,
    :class:`~uav_timewindow_env.dem.DEMConfig`), each refused naming it."""
    non_negative("margin", margin)
    non_negative("keep_clear_radius", keep_clear_radius)
    integer("max_tries", max_tries, 1)
    if max_tries > MAX_TRIES:
        raise ValueError(f"max_tries must be <= {MAX_TRIES}, got {max_tries}")


def _clear_probes(points: np.ndarray, radius: float) -> np.ndarray:
    """Probe points: each point itself and two rings (radius/2, radius) of 8 around it."""
    return points[:, None, :2] + _probe_offsets(float(radius))[None, :, :]


@functools.lru_cache(maxsize=16)
def _probe_offsets(radius: float) -> np.ndarray:
    """``(17, 2)`` offsets of :func:`_clear_probes` (read-only: shared)."""
    angles = np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False)
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    offsets = np.concatenate([np.zeros((1, 2)), 0.5 * radius * ring, radius * ring])
    offsets.setflags(write=False)
    return offsets
