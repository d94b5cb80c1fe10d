"""The compiled kernels (numba) of the world step, the observations and the reward parts.

Their spec is the docstring of the module that calls each one: :mod:`.core` (the step,
in its order), :mod:`.kinematics` (``integrate``), :mod:`.terrain` (Eq 1),
:mod:`.observations` (the table) and :mod:`.rewards` (the formulas). This module is the
only copy of that arithmetic in the package; ``tests/numpy_oracle.py`` keeps the numpy
version it replaced, and ``tests/test_kernels_differential.py`` holds the two to 1e-12.

Conventions: arrays in, preallocated arrays out, no Python objects; the outer loop runs
over the batch ``b``, the inner ones over UAVs ``u`` and pairs ``(i, j)``. The callers
validate shapes, dtypes and values; the kernels do not (a wrong shape reads out of
bounds). ``fastmath`` is off (it would reorder the floating point the differential test
checks) and division follows numpy (``error_model="numpy"``: no ``ZeroDivisionError``).
Every kernel is made by :func:`.kernel_cache.kernel`: compiled code is cached on disk,
so only the first start compiles, and the cache is keyed on the source of every kernel
module (an edit to a callee's file recompiles its callers; see :mod:`.kernel_cache` for
where the cache lives and what happens where nothing can be written).

``step_world``, ``observe`` and ``reward_parts`` loop over the batch with ``prange``,
which the serial kernels compile as ``range``; their ``*_parallel`` twins are the same
code compiled with ``parallel=True`` (compiled only when first called). Each scenario is
computed on its own rows (per-scenario scratch rows, no reduction across the batch), so
both give the same numbers to the bit. Which one runs, with how many threads, is
:mod:`.threads`'s decision (the serial kernels by default). ``BatchedEnv.step`` makes
one call, :func:`step_env`, which runs ``step_world``, ``estimated_arrival``,
``reward_parts`` and ``observe`` in that order (at ``B = 1`` numba's cost per call and
per argument is most of the time, so it takes few arguments: state, outputs and limits
as blocks), or on threads :func:`step_env_parallel`, the same code calling the
``*_parallel`` twins. :func:`place_peaks` places a random terrain's peaks
(:class:`~uav_timewindow_env.TerrainConfig`) from uniform numbers drawn ahead.

Inside the per-UAV loops the kernels index the batch arrays in place (``pos[b, u, 0]``)
rather than take views (``pos[b, u]``): every numba view is a new array whose reference
count goes up and down by atomic operations, which cost more than the arithmetic of a
small helper. The small helpers are inlined (``inline="always"``); the four kernels
``step_env`` calls are not (numba cannot inline a call with that many arguments).
"""

from __future__ import annotations

import math
import types

import numpy as np
from numba import prange

from .kernel_cache import kernel
from .layouts import (
    E_ACTIVE,
    E_ARRIVED,
    E_COLLIDED,
    E_CRASHED,
    E_OUT_OF_BOUNDS,
    E_TERMINATED,
    E_TRUNCATED,
    F_END_PARTS,
    F_ETA,
    F_FIRST_PART,
    F_REWARD,
    F_STEP_CLEARANCE,
    F_STEP_LENGTH,
    F_STEP_SEPARATION,
    L_ARRIVAL_RADIUS,
    L_COLLISION_DISTANCE,
    L_DT,
    L_FITNESS_RATE,
    L_MAX_CLIMB,
    L_MAX_STEPS,
    L_MAX_TURN,
    L_MIN_HEIGHT,
    L_MIN_TURN_RADIUS,
    L_SAFE_DISTANCE,
    L_V_MAX,
    L_V_MIN,
    L_WAIVER_RADIUS,
    LIMITS,
    P_ARRIVAL,
    P_CLEARANCE,
    P_CRASH,
    P_PROGRESS,
    P_SEPARATION,
    P_STEP_COST,
    P_SYNC,
    P_WINDOW,
    S_ARRIVAL_TIME,
    S_CLEARANCE,
    S_GAMMA,
    S_GOAL_DIST,
    S_MIN_CLEARANCE,
    S_MIN_SEPARATION,
    S_PATH_LENGTH,
    S_PSI,
    S_SPEED,
    W_SEPARATION_MARGIN,
    W_SHAPING_GAMMA,
    W_TIME_SCALE,
    W_WINDOW_BONUS,
)

__all__ = [
    "ARRIVED",
    "COLLIDED",
    "CRASHED",
    "FLYING",
    "GRID_HEADER",
    "LIMITS",
    "NEAREST",
    "NEED_MORE",
    "OUT_OF_BOUNDS",
    "PLACED",
    "TIMEOUT",
    "add_peak_if_clear",
    "estimated_arrival",
    "grid_height",
    "integrate_many",
    "observe",
    "observe_parallel",
    "peaks_height",
    "place_peaks",
    "reward_parts",
    "reward_parts_parallel",
    "sphere_entry_arcs",
    "step_env",
    "step_env_parallel",
    "step_world",
    "step_world_parallel",
    "sync_potentials",
    "terrain_heights",
    "timing_errors",
    "turn_limits",
    "two_line_heights",
    "wrap_angles",
]

# status codes (re-exported by .core, which documents them)
FLYING, ARRIVED, CRASHED, COLLIDED, OUT_OF_BOUNDS, TIMEOUT = range(6)

# observation layout (.observations.FEATURES): own features, then 8 per neighbour
_OWN = 22
_NEIGHBOUR = 8
# the header row of an elevation grid block (:func:`grid_height`), its entries in order
G_X0, G_Y0, G_INV_DX, G_INV_DY, G_NX, G_NY = range(6)
#: the header's length: a grid block has at least this many columns
GRID_HEADER = 6
#: a neighbour-table entry that :func:`observe` fills with the next nearest UAV in flight
#: (nearest-neighbour sensing; the graph's entries come first)
NEAREST = -1


def _parallel_twin(serial, name, calls=None):
    """The Python function behind the kernel ``serial`` compiled again under its own name (so that
    numba caches the two apart): with ``parallel=True``, or, given ``calls``
    ``{name: kernel}``, as a serial kernel that calls those kernels (the parallel twins)
    by those names instead of the module's."""
    fn = getattr(serial, "py_func", serial)  # plain Python with NUMBA_DISABLE_JIT=1
    scope = fn.__globals__ if calls is None else {**fn.__globals__, **calls}
    twin = types.FunctionType(fn.__code__, scope, name, fn.__defaults__, fn.__closure__)
    twin.__qualname__ = name
    twin.__doc__ = (f":func:`{fn.__name__}` calling the parallel twins of {', '.join(calls)}."
                    if calls else f":func:`{fn.__name__}` with its ``prange`` run on threads.")
    return kernel(twin) if calls else kernel(twin, parallel=True)


# ---------------------------------------------------------------------- kinematics


@kernel(inline="always")
def saturate(x):
    """``x`` clipped to ``[-1, 1]`` (NaN stays NaN, as with ``np.clip``)."""
    if x < -1.0:
        return -1.0
    if x > 1.0:
        return 1.0
    return x


@kernel(inline="always")
def wrap_angle(a):
    """An angle wrapped to ``[-pi, pi)``."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@kernel
def wrap_angles(a, out):
    """:func:`wrap_angle` of every entry of ``a`` into ``out`` (both ``(N,)``)."""
    for n in range(a.shape[0]):
        out[n] = wrap_angle(a[n])


@kernel(inline="always")
def turn_limit(speed, gamma, dt, max_turn, min_turn_radius):
    """The largest heading change (radians) in one step at ``speed`` and climb angle
    ``gamma``: ``max_turn``, or less where the radius limit (Eq 4) allows less, ``speed
    cos(gamma) dt / min_turn_radius`` (none with ``min_turn_radius = 0``)."""
    if min_turn_radius > 0.0:
        by_radius = speed * math.cos(gamma) * dt / min_turn_radius
    else:  # no radius limit (x / 0 = inf, also where the kernels run as Python)
        by_radius = math.inf
    return min(max_turn, by_radius)


@kernel
def turn_limits(speed, gamma, dt, max_turn, min_turn_radius, out):
    """:func:`turn_limit` of ``N`` UAVs (all arrays ``(N,)``)."""
    for n in range(speed.shape[0]):
        out[n] = turn_limit(speed[n], gamma[n], dt[n], max_turn[n], min_turn_radius[n])


@kernel(inline="always")
def integrate(turn, climb, throttle, psi, dt, v_min, v_max, max_turn, max_climb,
              min_turn_radius):
    """One UAV's kinematic step: ``(psi', gamma', v', dx, dy, dz)``."""
    speed = v_min + 0.5 * (throttle + 1.0) * (v_max - v_min)
    gamma = climb * max_climb
    step = speed * dt
    horiz = step * math.cos(gamma)
    new_psi = wrap_angle(psi + turn * turn_limit(speed, gamma, dt, max_turn, min_turn_radius))
    return (new_psi, gamma, speed, horiz * math.cos(new_psi), horiz * math.sin(new_psi),
            step * math.sin(gamma))


@kernel
def integrate_many(action, psi, dt, v_min, v_max, max_turn, max_climb, min_turn_radius,
                   new_psi, new_gamma, new_speed, disp):
    """:func:`integrate` for ``N`` UAVs: ``action`` and ``disp`` ``(N, 3)``, the rest
    ``(N,)``."""
    for n in range(psi.shape[0]):
        (new_psi[n], new_gamma[n], new_speed[n], disp[n, 0], disp[n, 1],
         disp[n, 2]) = integrate(
            action[n, 0], action[n, 1], action[n, 2], psi[n], dt[n], v_min[n], v_max[n],
            max_turn[n], max_climb[n], min_turn_radius[n],
        )


# ---------------------------------------------------------------------- terrain


@kernel(inline="always")
def peaks_height(x, y, base, peaks):
    """Eq 1 (usual form) at one point; ``peaks`` ``(P, 5)``."""
    total = 0.0
    for j in range(peaks.shape[0]):
        nx = (x - peaks[j, 0]) / peaks[j, 3]
        ny = (y - peaks[j, 1]) / peaks[j, 4]
        total += math.exp(-(nx * nx + ny * ny)) * peaks[j, 2]
    return base + total


@kernel(inline="always")
def grid_height(x, y, grids, b):
    """Bilinear interpolation of scenario ``b``'s elevation grid at one point; 0 where
    its grid block holds no grid (``nx = 0``).

    ``grids`` ``(B, 1 + ny, >= max(nx, 6))``: row 0 the header (``G_X0``, ``G_Y0`` the
    grid's first node, ``G_INV_DX``, ``G_INV_DY`` the reciprocal node spacings, ``G_NX``,
    ``G_NY`` the node counts, both >= 2 where a grid is held), then row ``1 + j`` the
    heights of the nodes ``(x0 + i dx, y0 + j dy)``, ``i < nx``. A point outside the grid
    takes the height of the nearest point of its edge (the coordinates are clamped)::

        u = (x - x0) / dx, v = (y - y0) / dy   (clamped to [0, nx - 1], [0, ny - 1])
        i = min(floor u, nx - 2), fx = u - i   (j, fy alike)
        z = (g[j, i] (1 - fx) + g[j, i+1] fx) (1 - fy) + (g[j+1, i] (1 - fx) + g[j+1, i+1] fx) fy
    """
    nx = int(grids[b, 0, G_NX])
    if nx == 0:
        return 0.0
    ny = int(grids[b, 0, G_NY])
    u = (x - grids[b, 0, G_X0]) * grids[b, 0, G_INV_DX]
    v = (y - grids[b, 0, G_Y0]) * grids[b, 0, G_INV_DY]
    u = u if u >= 0.0 else 0.0  # NaN -> 0
    v = v if v >= 0.0 else 0.0
    u = u if u <= nx - 1.0 else nx - 1.0
    v = v if v <= ny - 1.0 else ny - 1.0
    i = min(int(u), nx - 2)
    j = min(int(v), ny - 2)
    fx = u - i
    fy = v - j
    low = grids[b, 1 + j, i] * (1.0 - fx) + grids[b, 1 + j, i + 1] * fx
    high = grids[b, 2 + j, i] * (1.0 - fx) + grids[b, 2 + j, i + 1] * fx
    return low * (1.0 - fy) + high * fy


@kernel(inline="always")
def terrain_height(x, y, base, peaks, grid):
    """The terrain at one point: Eq 1 (usual form) of ``peaks`` ``(P, 5)`` over ``base``,
    plus the bilinear elevation grid of the block ``grid`` ``(1, 1 + ny, C)``
    (:func:`grid_height`; none where its header says ``nx = 0``)."""
    h = peaks_height(x, y, base, peaks)
    if grid[0, 0, G_NX] > 0.0:
        h += grid_height(x, y, grid, 0)
    return h


@kernel(inline="always")
def _terrain_height_of(x, y, base, peaks, grids, b):
    """:func:`terrain_height` of scenario ``b``'s terrain, ``peaks`` ``(B, P, 5)`` and
    ``grids`` ``(B, 1 + ny, C)`` read in place (the same operations in the same order:
    the same number)."""
    total = 0.0
    for j in range(peaks.shape[1]):
        nx = (x - peaks[b, j, 0]) / peaks[b, j, 3]
        ny = (y - peaks[b, j, 1]) / peaks[b, j, 4]
        total += math.exp(-(nx * nx + ny * ny)) * peaks[b, j, 2]
    h = base + total
    if grids[b, 0, G_NX] > 0.0:
        h += grid_height(x, y, grids, b)
    return h


# two_line_heights: a peak's terms along a line come from the exp recurrence (2 exp a line
# and peak, not one a point) while a + 2 n |b| + n^2 c, a bound on every exponent it meets,
# stays below this: no factor underflows or overflows (e^-300 ~ 5e-131) and the parts an
# exponent is formed from stay below 300 in size (their rounding is what the result
# carries); past it, one exp a point
_FACTOR_LIMIT = 300.0


@kernel(inline="always")
def _line_terms(ax, ay, e0, a, x, y, ux, uy, px, py, h, isx, isy, out):
    """Add one peak's term of Eq 1 at the points ``(x, y) + m (ux, uy)``, ``m = 1 ...
    len(out)``, to ``out``: the peak at ``(px, py)``, of height ``h`` and reciprocal
    spreads ``isx = 1 / sx``, ``isy = 1 / sy``; ``ax``, ``ay`` the start's offsets from
    the peak in spreads, ``a = ax^2 + ay^2``, ``e0 = exp(-a)``.

    Along the line the exponent is ``a + 2 b m + c m^2`` (``b = ax bx + ay by``,
    ``c = bx^2 + by^2``, ``(bx, by)`` the step in spreads), so the terms follow from
    ``e0``, ``r = exp(-(2 b + c))`` and ``d = exp(-2 c)``: ``E_m = E_(m-1) r_(m-1)``,
    ``r_m = r_(m-1) d``, the same numbers as one ``exp`` a point up to rounding."""
    n = out.shape[0]
    bx = ux * isx
    by = uy * isy
    b = ax * bx + ay * by
    c = bx * bx + by * by
    if a + 2.0 * n * abs(b) + n * n * c <= _FACTOR_LIMIT:
        r = math.exp(-(2.0 * b + c))
        d = math.exp(-2.0 * c)
        e = e0
        for m in range(n):
            e *= r
            r *= d
            out[m] += e * h
    else:  # far from the peak, or long steps: each point's exponent directly
        for m in range(n):
            nx = (x + (m + 1) * ux - px) * isx
            ny = (y + (m + 1) * uy - py) * isy
            out[m] += math.exp(-(nx * nx + ny * ny)) * h


@kernel(inline="always")
def two_line_heights(x, y, ux, uy, wx, wy, base, peaks, grids, b, out_u, out_w):
    """Eq 1 at the points ``(x, y) + m (ux, uy)``, ``m = 1 ... len(out_u)``, into
    ``out_u`` and at ``(x, y) + m (wx, wy)``, ``m = 1 ... len(out_w)``, into ``out_w``:
    equally spaced probes along two lines from one point (the observation's look-ahead
    and route probes). Each peak costs 5 ``exp`` and 2 divisions (its reciprocal
    spreads) for both lines (:func:`_line_terms`) instead of one ``exp`` and 2 divisions
    a point; the terms are summed over the peaks in order and added to ``base`` as
    :func:`terrain_height` does.

    Equal to :func:`terrain_height` at those points up to rounding, not to the bit: the
    recurrence forms each exponent from parts up to ``_FACTOR_LIMIT`` (300) in size, so a
    term carries a relative error of up to about 1e-13 by a worst-case count of the
    roundings. Measured: at most 2.5e-14 of ``|base| + sum_j h_j`` over 200,000 random
    lines and lines aimed at a peak from afar (``tests/test_kernels_differential.py``
    holds it to 1e-13). The observations are float32, so this shows only where a value
    lies next to a float32 rounding boundary (one float32 step, as the differential
    tests allow). Scenario ``b``'s elevation grid (``grids``, :func:`grid_height`) is
    then added point by point, as :func:`terrain_height` adds it."""
    for m in range(out_u.shape[0]):
        out_u[m] = 0.0
    for m in range(out_w.shape[0]):
        out_w[m] = 0.0
    for j in range(peaks.shape[0]):
        px = peaks[j, 0]
        py = peaks[j, 1]
        h = peaks[j, 2]
        isx = 1.0 / peaks[j, 3]
        isy = 1.0 / peaks[j, 4]
        ax = (x - px) * isx
        ay = (y - py) * isy
        a = ax * ax + ay * ay
        e0 = math.exp(-a)
        _line_terms(ax, ay, e0, a, x, y, ux, uy, px, py, h, isx, isy, out_u)
        _line_terms(ax, ay, e0, a, x, y, wx, wy, px, py, h, isx, isy, out_w)
    for m in range(out_u.shape[0]):
        out_u[m] = base + out_u[m]
    for m in range(out_w.shape[0]):
        out_w[m] = base + out_w[m]
    if grids[b, 0, G_NX] > 0.0:
        for m in range(out_u.shape[0]):
            out_u[m] += grid_height(x + (m + 1) * ux, y + (m + 1) * uy, grids, b)
        for m in range(out_w.shape[0]):
            out_w[m] += grid_height(x + (m + 1) * wx, y + (m + 1) * wy, grids, b)


@kernel
def terrain_heights(x, y, base, peaks, grids, out):
    """Heights of ``N`` terrains at ``M`` points each: ``x``, ``y``, ``out`` ``(N, M)``,
    ``base`` ``(N,)``, ``peaks`` ``(N, P, 5)``, ``grids`` ``(N, 1 + ny, C)`` the elevation
    grid blocks (:func:`grid_height`)."""
    for n in range(x.shape[0]):
        for m in range(x.shape[1]):
            h = peaks_height(x[n, m], y[n, m], base[n], peaks[n])
            if grids[n, 0, G_NX] > 0.0:
                h += grid_height(x[n, m], y[n, m], grids, n)
            out[n, m] = h


@kernel
def add_peak_if_clear(x, y, peak, current, ceiling):
    """Add the terrain of ``peak`` ``(1, 5)`` to the heights ``current`` at the points
    ``x``, ``y`` (all ``(M,)``) if every sum stays at most ``ceiling``; whether it did
    (``current`` is left as it was when not)."""
    n_points = x.shape[0]
    total = np.empty(n_points)
    for m in range(n_points):
        h = current[m] + peaks_height(x[m], y[m], 0.0, peak)
        if not h <= ceiling[m]:
            return False
        total[m] = h
    current[:] = total
    return True


@kernel
def _points_fit(points, lower, upper, base, peaks, grid, floor):
    """Every row of ``points`` ``(N, 3)`` finite, inside the box and more than ``floor``
    above the terrain."""
    for i in range(points.shape[0]):
        for k in range(3):
            v = points[i, k]
            if not (math.isfinite(v) and lower[k] <= v <= upper[k]):
                return False
        if not (points[i, 2] - terrain_height(points[i, 0], points[i, 1], base, peaks, grid)
                > floor):
            return False
    return True


@kernel
def scenario_fits(lower, upper, starts, goals, windows, headings, speeds, common, base,
                  peaks, grid, min_height, v_min, v_max, safe_distance):
    """Whether a :class:`~uav_timewindow_env.Scenario`'s arrays pass every check of its
    validation that looks at their values (all finite, ``lower < upper``, starts and goals
    inside the box and more than ``max(min_height, 0)`` above the terrain, ``0 <= lo <= hi``
    for every window, start speeds in ``[v_min, v_max]``, starts at least
    ``safe_distance`` apart), in one pass: the cheap all-is-well answer of a reset.
    ``False`` says only that some check fails; the caller then runs the checks one by one
    to name it."""
    for k in range(3):
        if not (math.isfinite(lower[k]) and math.isfinite(upper[k])
                and math.isfinite(common[k]) and lower[k] < upper[k]):
            return False
    floor = max(min_height, 0.0)
    if not (_points_fit(starts, lower, upper, base, peaks, grid, floor)
            and _points_fit(goals, lower, upper, base, peaks, grid, floor)):
        return False
    n = starts.shape[0]
    for i in range(n):
        lo, hi = windows[i, 0], windows[i, 1]
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
            return False
        if not (math.isfinite(headings[i]) and v_min <= speeds[i] <= v_max):
            return False
    for i in range(n):
        for j in range(i + 1, n):
            dx = starts[i, 0] - starts[j, 0]
            dy = starts[i, 1] - starts[j, 1]
            dz = starts[i, 2] - starts[j, 2]
            if not math.sqrt(dx * dx + dy * dy + dz * dz) >= safe_distance:
                return False
    return True


@kernel
def peaks_fit(base, peaks):
    """Whether a :class:`~uav_timewindow_env.Terrain`'s values pass its validation: the
    base height and every peak finite, heights ``>= 0``, spreads ``> 0``."""
    if not math.isfinite(base):
        return False
    for j in range(peaks.shape[0]):
        for k in range(5):
            if not math.isfinite(peaks[j, k]):
                return False
        if not (peaks[j, 2] >= 0.0 and peaks[j, 3] > 0.0 and peaks[j, 4] > 0.0):
            return False
    return True


PLACED = -1  # place_peaks: every peak placed
NEED_MORE = -2  # place_peaks: the uniform numbers ran out before it was done


@kernel
def place_peaks(uniform, box, ranges, max_tries, x, y, current, ceiling, peaks, used):
    """:meth:`~uav_timewindow_env.TerrainConfig.sample`'s tries, in its order: peak after
    peak, each try drawn from the next 5 of ``uniform`` (numbers in ``[0, 1)``: centre x,
    centre y, height, spread x, spread y, each ``lo + (hi - lo) u``) and kept when
    :func:`add_peak_if_clear` keeps it, up to ``max_tries`` tries a peak.

    :param box: ``(2, 2)`` the centres' lower and upper corner (x, y).
    :param ranges: ``(2, 2)`` the height range and the spread range.
    :param peaks: ``(P, 5)`` out: the peaks placed. ``used[0]`` out: numbers consumed.
    :returns: :data:`PLACED`, :data:`NEED_MORE`, or the index of the peak that found no
        place in ``max_tries`` tries.
    """
    k = 0
    for j in range(peaks.shape[0]):
        placed = False
        for _ in range(max_tries):
            if k + 5 > uniform.shape[0]:
                used[0] = k
                return NEED_MORE
            peak = peaks[j : j + 1]
            peak[0, 0] = box[0, 0] + (box[1, 0] - box[0, 0]) * uniform[k]
            peak[0, 1] = box[0, 1] + (box[1, 1] - box[0, 1]) * uniform[k + 1]
            peak[0, 2] = ranges[0, 0] + (ranges[0, 1] - ranges[0, 0]) * uniform[k + 2]
            peak[0, 3] = ranges[1, 0] + (ranges[1, 1] - ranges[1, 0]) * uniform[k + 3]
            peak[0, 4] = ranges[1, 0] + (ranges[1, 1] - ranges[1, 0]) * uniform[k + 4]
            k += 5
            if add_peak_if_clear(x, y, peak, current, ceiling):
                placed = True
                break
        if not placed:
            used[0] = k
            return j
    used[0] = k
    return PLACED


# ---------------------------------------------------------------------- world step


@kernel(inline="always")
def sphere_hit(rx, ry, rz, dx, dy, dz, radius):
    """Where the segment ``p -> p + d`` first meets the sphere of ``radius`` around ``c``,
    ``r = p - c``: ``(meets, s)``, ``s`` in ``[0, 1]`` the fraction of the segment before
    it (0 when ``p`` lies inside). A segment of length 0 meets it only from inside."""
    a = max(dx * dx + dy * dy + dz * dz, 1e-300)
    half_b = rx * dx + ry * dy + rz * dz
    c = rx * rx + ry * ry + rz * rz - radius * radius
    disc = half_b * half_b - a * c
    s = (-half_b - math.sqrt(max(disc, 0.0))) / a
    if c <= 0.0:
        s = 0.0
    return disc >= 0.0 and 0.0 <= s <= 1.0, s


@kernel(inline="always")
def arrival_fraction(pos, goals, b, u, dx, dy, dz, radius):
    """Where UAV ``u``'s segment ``p -> p + d`` (``p = pos[b, u]``) first meets its slot
    sphere (:func:`sphere_hit`): ``(arrives, s)``, ``s`` in ``[0, 1]`` the fraction of
    the step flown when it arrives."""
    return sphere_hit(pos[b, u, 0] - goals[b, u, 0], pos[b, u, 1] - goals[b, u, 1],
                      pos[b, u, 2] - goals[b, u, 2], dx, dy, dz, radius)


@kernel
def sphere_entry_arcs(paths, centres, radius, out):
    """The arc length along each polyline ``paths[n]`` ``(P, 3)`` at which it first
    comes within ``radius`` of ``centres[n]`` (:func:`sphere_hit` per segment, in
    order), ``inf`` where it never does, into ``out`` ``(N,)``."""
    for n in range(paths.shape[0]):
        best = math.inf
        acc = 0.0
        for i in range(paths.shape[1] - 1):
            dx = paths[n, i + 1, 0] - paths[n, i, 0]
            dy = paths[n, i + 1, 1] - paths[n, i, 1]
            dz = paths[n, i + 1, 2] - paths[n, i, 2]
            length = math.sqrt(dx * dx + dy * dy + dz * dz)
            acc += length
            hit, s = sphere_hit(paths[n, i, 0] - centres[n, 0], paths[n, i, 1] - centres[n, 1],
                                paths[n, i, 2] - centres[n, 2], dx, dy, dz, radius)
            if hit:
                best = min(best, (acc - length) + s * length)
        out[n] = best


@kernel(inline="always")
def outside_box(pos, b, u, lower, upper):
    """The point ``pos[b, u]`` lies outside scenario ``b``'s box ``[lower, upper]``
    (``(B, 1, 3)``)."""
    for k in range(3):
        if pos[b, u, k] < lower[b, 0, k] or pos[b, u, k] > upper[b, 0, k]:
            return True
    return False


@kernel(inline="always")
def terrain_clearance(pos, b, u, base, peaks, grids):
    """Height of the point ``pos[b, u]`` above scenario ``b``'s terrain (``base`` ``(B,)``,
    ``peaks`` ``(B, P, 5)``, ``grids`` ``(B, 1 + ny, C)``)."""
    return pos[b, u, 2] - _terrain_height_of(pos[b, u, 0], pos[b, u, 1], base[b], peaks,
                                             grids, b)


@kernel(inline="always")
def closest_approach(prev, new, b, i, j):
    """Closest distance of UAVs ``i`` and ``j`` of scenario ``b`` flying ``prev -> new``
    (``(B, U, 3)``) linearly during one step."""
    rx = prev[b, i, 0] - prev[b, j, 0]
    ry = prev[b, i, 1] - prev[b, j, 1]
    rz = prev[b, i, 2] - prev[b, j, 2]
    # relative displacement, from each UAV's own displacement new - prev
    dx = (new[b, i, 0] - prev[b, i, 0]) - (new[b, j, 0] - prev[b, j, 0])
    dy = (new[b, i, 1] - prev[b, i, 1]) - (new[b, j, 1] - prev[b, j, 1])
    dz = (new[b, i, 2] - prev[b, i, 2]) - (new[b, j, 2] - prev[b, j, 2])
    dd = dx * dx + dy * dy + dz * dz
    s = -(rx * dx + ry * dy + rz * dz) / (dd + 1e-300)
    s = min(max(s, 0.0), 1.0)
    cx = rx + s * dx
    cy = ry + s * dy
    cz = rz + s * dz
    return math.sqrt(cx * cx + cy * cy + cz * cz)


@kernel(inline="always")
def near_slot(pos, goals, b, u, radius):
    """The point ``pos[b, u]`` lies within ``radius`` of UAV ``u``'s slot."""
    ox = pos[b, u, 0] - goals[b, u, 0]
    oy = pos[b, u, 1] - goals[b, u, 1]
    oz = pos[b, u, 2] - goals[b, u, 2]
    return ox * ox + oy * oy + oz * oz <= radius * radius


@kernel(inline="always")
def separation(prev, new, flags, goals, b, waiver_radius, any_waiver, floats):
    """Step 5 of scenario ``b``: every UAV's closest approach to any other during the step,
    over the unique pairs of UAVs both flying and not both near their slots (``inf`` when
    no pair counts), into ``floats[F_STEP_SEPARATION, b]``.

    :param prev: ``(B, U, 3)`` positions before the step; ``new`` after it.
    :param flags: ``(len(FLAG_ROWS), B, U)`` the step's flags, ``E_ACTIVE`` read.
    :param goals: ``(B, U, 3)`` the slots; ``waiver_radius`` and ``any_waiver`` (some
        scenario of the batch has a radius ``> 0``) the slot waiver.

    Every array is indexed in place: no views (each costs an atomic reference count in
    and out, more than the arithmetic here)."""
    n_uavs = goals.shape[1]
    for u in range(n_uavs):
        floats[F_STEP_SEPARATION, b, u] = math.inf
    for i in range(n_uavs):
        if not flags[E_ACTIVE, b, i]:
            continue
        near_i = any_waiver and near_slot(new, goals, b, i, waiver_radius)
        for j in range(i + 1, n_uavs):
            if not flags[E_ACTIVE, b, j]:
                continue
            if near_i and near_slot(new, goals, b, j, waiver_radius):
                continue
            d = closest_approach(prev, new, b, i, j)
            if d < floats[F_STEP_SEPARATION, b, i]:
                floats[F_STEP_SEPARATION, b, i] = d
            if d < floats[F_STEP_SEPARATION, b, j]:
                floats[F_STEP_SEPARATION, b, j] = d


@kernel(inline="always")
def _advance_clock(b, limits, time, steps, new_time, new_steps, truncated):
    """Step 6's clock of scenario ``b``: ``t + dt``, one step more, and whether that is
    ``max_steps`` (truncation). ``time``, ``steps``, ``truncated`` ``(B,)``."""
    new_time[b] = time[b] + limits[L_DT, b, 0]
    new_steps[b] = steps[b] + 1
    truncated[b] = new_steps[b] >= limits[L_MAX_STEPS, b, 0]


@kernel(inline="always")
def _fly(b, actions, goals, limits, pos, state, status, time, new_pos, floats, flags):
    """Steps 1-2 of scenario ``b``: each UAV flying at the start of the step integrates
    its action (clipped into ``[-1, 1]``; :func:`integrate`) and stops where the segment
    first meets its slot sphere, its arrival time interpolated inside the step; the others
    stay frozen where their flight ended.

    :param actions: ``(B, U, 3)``; ``goals`` ``(B, U, 3)``; ``limits`` the limit block.
    :param pos: ``(B, U, 3)``, ``state`` the state block, ``status`` ``(B, U)``, ``time``
        ``(B,)``: before the step.
    :param new_pos: ``(B, U, 3)`` out; ``floats`` out rows ``S_PSI``, ``S_GAMMA``,
        ``S_SPEED``, ``S_ARRIVAL_TIME``, ``F_STEP_LENGTH``; ``flags`` out rows
        ``E_ACTIVE``, ``E_ARRIVED``.
    """
    t_dt = limits[L_DT, b, 0]
    for u in range(status.shape[1]):
        fly = status[b, u] == FLYING
        flags[E_ACTIVE, b, u] = fly
        if not fly:  # frozen where its flight ended
            new_pos[b, u, 0] = pos[b, u, 0]
            new_pos[b, u, 1] = pos[b, u, 1]
            new_pos[b, u, 2] = pos[b, u, 2]
            floats[S_PSI, b, u] = state[S_PSI, b, u]
            floats[S_GAMMA, b, u] = state[S_GAMMA, b, u]
            floats[S_SPEED, b, u] = state[S_SPEED, b, u]
            floats[S_ARRIVAL_TIME, b, u] = state[S_ARRIVAL_TIME, b, u]
            floats[F_STEP_LENGTH, b, u] = 0.0
            flags[E_ARRIVED, b, u] = False
            continue
        p_psi, p_gamma, p_speed, dx, dy, dz = integrate(
            # float(): float32 actions read as the doubles they are, compiled or not
            saturate(float(actions[b, u, 0])), saturate(float(actions[b, u, 1])),
            saturate(float(actions[b, u, 2])), state[S_PSI, b, u], t_dt,
            limits[L_V_MIN, b, 0], limits[L_V_MAX, b, 0], limits[L_MAX_TURN, b, 0],
            limits[L_MAX_CLIMB, b, 0], limits[L_MIN_TURN_RADIUS, b, 0],
        )
        hit, s_hit = arrival_fraction(pos, goals, b, u, dx, dy, dz,
                                      limits[L_ARRIVAL_RADIUS, b, 0])
        frac = s_hit if hit else 1.0
        new_pos[b, u, 0] = pos[b, u, 0] + frac * dx
        new_pos[b, u, 1] = pos[b, u, 1] + frac * dy
        new_pos[b, u, 2] = pos[b, u, 2] + frac * dz
        floats[S_PSI, b, u] = p_psi
        floats[S_GAMMA, b, u] = p_gamma
        floats[S_SPEED, b, u] = p_speed
        floats[F_STEP_LENGTH, b, u] = frac * p_speed * t_dt
        flags[E_ARRIVED, b, u] = hit
        # interpolated inside the step
        floats[S_ARRIVAL_TIME, b, u] = (time[b] + frac * t_dt if hit
                                        else state[S_ARRIVAL_TIME, b, u])


@kernel(inline="always")
def _end_flights(b, goals, lower, upper, base_height, peaks, grids, limits, state, status,
                 new_pos,
                 floats, flags, new_status, truncated):
    """Steps 3-5's terminations of scenario ``b`` and the rest of its state: a UAV that
    flew and did not arrive leaves the box, else crashes into the terrain, else collides
    (the step's separation below ``collision_distance``), else times out at
    ``max_steps``; the clearance, distance to the slot, path length and the minima so far.

    :param goals: ``(B, U, 3)``; ``lower``, ``upper`` ``(B, 1, 3)`` the box;
        ``base_height`` ``(B,)``, ``peaks`` ``(B, P, 5)``, ``grids`` ``(B, 1 + ny, C)`` the
        terrain.
    :param state: the state block and ``status`` ``(B, U)`` before the step.
    :param new_pos: ``(B, U, 3)`` after it; ``floats`` and ``flags`` as :func:`_fly` and
        :func:`separation` wrote them, out the rest of their rows; ``new_status`` ``(B, U)``
        out; ``truncated`` ``(B,)`` the clock's.
    """
    collision = limits[L_COLLISION_DISTANCE, b, 0]
    for u in range(status.shape[1]):
        active = flags[E_ACTIVE, b, u]
        if active:
            height = terrain_clearance(new_pos, b, u, base_height, peaks, grids)
        else:  # frozen: the clearance computed where its flight ended
            height = state[S_CLEARANCE, b, u]
        floats[F_STEP_CLEARANCE, b, u] = height
        going = active and not flags[E_ARRIVED, b, u]
        oob = going and outside_box(new_pos, b, u, lower, upper)
        going = going and not oob
        crash = going and height <= 0.0
        going = going and not crash
        hit = going and floats[F_STEP_SEPARATION, b, u] < collision
        flags[E_OUT_OF_BOUNDS, b, u] = oob
        flags[E_CRASHED, b, u] = crash
        flags[E_COLLIDED, b, u] = hit
        gx = goals[b, u, 0] - new_pos[b, u, 0]
        gy = goals[b, u, 1] - new_pos[b, u, 1]
        gz = goals[b, u, 2] - new_pos[b, u, 2]
        floats[S_GOAL_DIST, b, u] = math.sqrt(gx * gx + gy * gy + gz * gz)
        floats[S_PATH_LENGTH, b, u] = (state[S_PATH_LENGTH, b, u]
                                       + floats[F_STEP_LENGTH, b, u])
        floats[S_CLEARANCE, b, u] = height
        floats[S_MIN_CLEARANCE, b, u] = min(state[S_MIN_CLEARANCE, b, u], height)
        floats[S_MIN_SEPARATION, b, u] = min(state[S_MIN_SEPARATION, b, u],
                                             floats[F_STEP_SEPARATION, b, u])
        if not active:
            new_status[b, u] = status[b, u]
        elif flags[E_ARRIVED, b, u]:
            new_status[b, u] = ARRIVED
        elif oob:
            new_status[b, u] = OUT_OF_BOUNDS
        elif crash:
            new_status[b, u] = CRASHED
        elif hit:
            new_status[b, u] = COLLIDED
        elif truncated[b]:
            new_status[b, u] = TIMEOUT
        else:
            new_status[b, u] = FLYING


@kernel
def step_world(actions, goals, lower, upper, base_height, peaks, grids, limits, any_waiver,
               pos, state, status, time, steps,
               new_pos, floats, flags, new_status, new_time, new_steps, truncated):
    """One step of every scenario (:mod:`.core`'s steps 1-6), in named stages per
    scenario: the clock (:func:`_advance_clock`), the flights (:func:`_fly`), the pairs'
    closest approaches (:func:`separation`), the terminations and the rest of the state
    (:func:`_end_flights`).

    :param actions: ``(B, U, 3)`` finite actions (clipped here).
    :param goals: ``(B, U, 3)`` the slots; ``lower``, ``upper`` ``(B, 1, 3)`` the box;
        ``base_height`` ``(B,)``, ``peaks`` ``(B, P, 5)``, ``grids`` ``(B, 1 + ny, C)`` the
        terrain (Eq 1 and the elevation grid, :func:`grid_height`).
    :param limits: ``(len(LIMITS), B, 1)`` the limit block (rows ``L_*``).
    :param any_waiver: some scenario has a separation waiver radius ``> 0``.
    :param pos: ``(B, U, 3)``, ``state`` ``(>= len(STATE_ROWS), B, U)`` (rows ``S_*``),
        ``status`` ``(B, U)`` int8, ``time`` ``(B,)``, ``steps`` ``(B,)`` int64: before the
        step.
    :param new_pos: out, as ``pos``; ``floats`` ``(>= CORE_FLOATS, B, U)`` out, the state
        after the step (rows ``S_*``) and the step's ``F_STEP_*`` rows; ``flags``
        ``(>= CORE_FLAGS, B, U)`` out, rows ``E_ACTIVE`` ... ``E_OUT_OF_BOUNDS``;
        ``new_status``, ``new_time``, ``new_steps`` out, as before the step;
        ``truncated`` ``(B,)`` out.
    """
    n_envs = status.shape[0]
    for b in prange(n_envs):
        _advance_clock(b, limits, time, steps, new_time, new_steps, truncated)  # 6
        _fly(b, actions, goals, limits, pos, state, status, time, new_pos, floats,
             flags)  # 1-2
        separation(pos, new_pos, flags, goals, b, limits[L_WAIVER_RADIUS, b, 0],
                   any_waiver, floats)  # 5
        _end_flights(b, goals, lower, upper, base_height, peaks, grids, limits, state, status,
                     new_pos, floats, flags, new_status, truncated)  # 3-5, 6


step_world_parallel = _parallel_twin(step_world, "step_world_parallel")


# ---------------------------------------------------------------------- observations


@kernel
def estimated_arrival(time, goal_dist, arrival_radius, speed, status, arrival_time, out):
    """``(B, U)`` estimated arrival times ``t + max(|g - p| - R, 0) / v`` while flying or
    timed out, the actual arrival time once arrived, NaN after a failure."""
    n_envs, n_uavs = status.shape
    for b in range(n_envs):
        for u in range(n_uavs):
            code = status[b, u]
            if code == ARRIVED:
                out[b, u] = arrival_time[b, u]
            elif code == FLYING or code == TIMEOUT:
                to_go = max(goal_dist[b, u] - arrival_radius[b, 0], 0.0)
                out[b, u] = time[b] + to_go / speed[b, u]
            else:
                out[b, u] = math.nan


@kernel(inline="always")
def neighbour_flag(code):
    """A neighbour's status flag: 1 flying (or timed out, still in the air), 0.5 arrived,
    0 failed."""
    if code == FLYING or code == TIMEOUT:
        return 1.0
    if code == ARRIVED:
        return 0.5
    return 0.0


@kernel(inline="always")
def _own_features(b, u, pos, state, goals, windows, lower, limits, t, span_x, span_y,
                  span_z, diagonal, horizon, z_scale, cos_p, sin_p, eta_err, eta_off, out):
    """Features 0-16 of UAV ``u`` of scenario ``b`` (the table of :mod:`.observations`):
    its position in the box, heading, climb, speed, the offset and distance to its slot,
    the window's edges and the speed that arrives at its centre, the timing error at two
    scales, the clearance. ``span_*`` the box's extents, ``diagonal`` its diagonal,
    ``horizon`` the episode's length in seconds, ``z_scale`` 5 over the box's height,
    ``t`` the clock; ``cos_p``, ``sin_p`` of
    the heading; ``eta_err``, ``eta_off`` the eta's offset from the window centre, over
    ``horizon`` and in seconds."""
    x0 = pos[b, u, 0]
    y0 = pos[b, u, 1]
    z0 = pos[b, u, 2]
    lo_v = limits[L_V_MIN, b, 0]
    v_span = max(limits[L_V_MAX, b, 0] - lo_v, 1e-12)
    lo = windows[b, u, 0]
    hi = windows[b, u, 1]
    left = 0.5 * (lo + hi) - t
    to_go = max(state[S_GOAL_DIST, b, u] - limits[L_ARRIVAL_RADIUS, b, 0], 0.0)
    on_time = to_go / left if left > 0.0 else math.inf
    out[b, u, 0] = saturate(2.0 * (x0 - lower[b, 0, 0]) / span_x - 1.0)
    out[b, u, 1] = saturate(2.0 * (y0 - lower[b, 0, 1]) / span_y - 1.0)
    out[b, u, 2] = saturate(2.0 * (z0 - lower[b, 0, 2]) / span_z - 1.0)
    out[b, u, 3] = saturate(cos_p)
    out[b, u, 4] = saturate(sin_p)
    out[b, u, 5] = saturate(state[S_GAMMA, b, u] / limits[L_MAX_CLIMB, b, 0])
    out[b, u, 6] = saturate(2.0 * (state[S_SPEED, b, u] - lo_v) / v_span - 1.0)
    out[b, u, 7] = saturate((goals[b, u, 0] - x0) / span_x)
    out[b, u, 8] = saturate((goals[b, u, 1] - y0) / span_y)
    out[b, u, 9] = saturate((goals[b, u, 2] - z0) / span_z)
    out[b, u, 10] = saturate(state[S_GOAL_DIST, b, u] / diagonal)
    out[b, u, 11] = saturate((lo - t) / horizon)
    out[b, u, 12] = saturate((hi - t) / horizon)
    out[b, u, 13] = saturate(2.0 * (on_time - lo_v) / v_span - 1.0)
    out[b, u, 14] = saturate(eta_err)
    out[b, u, 15] = saturate(eta_off / (hi - lo + 2.0 * limits[L_DT, b, 0]))
    out[b, u, 16] = saturate(state[S_CLEARANCE, b, u] * z_scale)


@kernel(inline="always")
def _terrain_features(b, u, pos, goals, base_height, peaks, grids, lookahead, look_at,
                      look_unit,
                      route, tan_climb, z_scale, d0, d1, sin_g, look_ground, route_ground,
                      out):
    """Features 17-21 of UAV ``u`` of scenario ``b``: the clearance under the look-ahead
    probes along its flight direction (``d0``, ``d1``, ``sin_g`` its components), the
    most the terrain rises above the straight line to the slot and the climb that line
    would need against the climb limit (``tan_climb``). Both lines' terrain comes from
    one :func:`two_line_heights` into the scratch rows ``look_ground``, ``route_ground``;
    ``look_at[k]`` is probe ``k``'s point on the first line (multiples of ``look_unit``)."""
    x0 = pos[b, u, 0]
    y0 = pos[b, u, 1]
    z0 = pos[b, u, 2]
    gx = goals[b, u, 0] - x0
    gy = goals[b, u, 1] - y0
    gz = goals[b, u, 2] - z0
    route_unit = route[0]
    two_line_heights(x0, y0, look_unit * d0, look_unit * d1, route_unit * gx,
                     route_unit * gy, base_height[b], peaks[b], grids, b, look_ground,
                     route_ground)
    for k in range(lookahead.shape[0]):
        pz = z0 + lookahead[k] * sin_g
        out[b, u, 17 + k] = saturate((pz - look_ground[look_at[k]]) * z_scale)
    climb_room = math.sqrt(gx * gx + gy * gy) * tan_climb
    above_line = -math.inf
    climb_need = -math.inf
    for k in range(route.shape[0]):
        s = route[k]
        ground = route_ground[k]
        above_line = max(above_line, ground - (z0 + s * gz))
        climb_need = max(climb_need, (ground - z0) / max(s * climb_room, 1e-9))
    out[b, u, 20] = saturate(above_line * z_scale)
    out[b, u, 21] = saturate(climb_need)


@kernel(inline="always")
def next_nearest(b, u, pos, status, d_after, j_after):
    """The UAV of scenario ``b`` nearest to UAV ``u`` that is still in the air (flying
    or timed out), other than ``u``, among those after ``(d_after, j_after)`` in the
    order of (squared distance, index): ``(j, d)``, or ``(-1, inf)`` when none is left.
    Called with ``(-1.0, -1)`` it gives the nearest; with the last answer, the next."""
    x0 = pos[b, u, 0]
    y0 = pos[b, u, 1]
    z0 = pos[b, u, 2]
    best_j = -1
    best_d = math.inf
    for j in range(status.shape[1]):
        if j == u or not (status[b, j] == FLYING or status[b, j] == TIMEOUT):
            continue
        dx = pos[b, j, 0] - x0
        dy = pos[b, j, 1] - y0
        dz = pos[b, j, 2] - z0
        d = dx * dx + dy * dy + dz * dz
        if (d > d_after or (d == d_after and j > j_after)) and (
                d < best_d or (d == best_d and j < best_j)):
            best_j = j
            best_d = d
    return best_j, best_d


@kernel(inline="always")
def _neighbour_features(b, u, pos, status, neighbours, neighbour_valid, vel_rows,
                        eta_err_rows, span_x, span_y, span_z, two_v, out):
    """Features ``22 + 8 k ...`` of UAV ``u`` of scenario ``b``, for each neighbour slot
    ``k``: the neighbour's offset and relative velocity (``vel_rows`` ``(B, U, 3)``, over
    ``two_v = 2 v_max``), its timing error (``eta_err_rows`` ``(B, U)``) and its status
    flag; zeros for a padding slot or a failed neighbour. A slot whose table entry is
    :data:`NEAREST` holds the next of ``u``'s nearest UAVs in the air
    (:func:`next_nearest`: the first such slot the nearest, the second the next), zeros
    when fewer are left."""
    x0 = pos[b, u, 0]
    y0 = pos[b, u, 1]
    z0 = pos[b, u, 2]
    near_j = -1
    near_d = -1.0
    for k in range(neighbours.shape[2]):
        j = neighbours[b, u, k]
        valid = neighbour_valid[b, u, k]
        if j == NEAREST:
            near_j, near_d = next_nearest(b, u, pos, status, near_d, near_j)
            j = u if near_j < 0 else near_j
            valid = near_j >= 0
        flag = neighbour_flag(status[b, j]) * (1.0 if valid else 0.0)
        keep = 1.0 if flag > 0.0 else 0.0
        at = _OWN + _NEIGHBOUR * k
        out[b, u, at + 0] = saturate((pos[b, j, 0] - x0) / span_x * keep)
        out[b, u, at + 1] = saturate((pos[b, j, 1] - y0) / span_y * keep)
        out[b, u, at + 2] = saturate((pos[b, j, 2] - z0) / span_z * keep)
        out[b, u, at + 3] = saturate((vel_rows[b, j, 0] - vel_rows[b, u, 0]) / two_v * keep)
        out[b, u, at + 4] = saturate((vel_rows[b, j, 1] - vel_rows[b, u, 1]) / two_v * keep)
        out[b, u, at + 5] = saturate((vel_rows[b, j, 2] - vel_rows[b, u, 2]) / two_v * keep)
        out[b, u, at + 6] = saturate(eta_err_rows[b, j] * keep)
        out[b, u, at + 7] = saturate(flag * keep)


@kernel
def observe(eta, pos, state, status, time, goals, windows, lower, upper, base_height, peaks,
            grids, limits, neighbours, neighbour_valid, lookahead, route, observed, out):
    """Every UAV's observation (the table of :mod:`.observations`) into the float32
    ``out`` ``(B, U, 22 + 8 K)``, in three stages per UAV: its own state
    (:func:`_own_features`), the terrain ahead and toward its slot
    (:func:`_terrain_features`), its neighbours (:func:`_neighbour_features`, once every
    UAV's velocity and timing error of the scenario are known).

    :param eta: ``(B, U)`` the estimated arrival times.
    :param pos: ``(B, U, 3)``; ``state`` the state block (rows ``S_*``); ``status``
        ``(B, U)``; ``time`` ``(B,)``.
    :param goals: ``(B, U, 3)``; ``windows`` ``(B, U, 2)``; ``lower``, ``upper``
        ``(B, 1, 3)``; ``base_height`` ``(B,)``, ``peaks`` ``(B, P, 5)``, ``grids`` ``(B, 1 + ny,
        C)``; ``limits`` the
        limit block (rows ``L_*``).
    :param neighbours: ``(B, U, K)`` intp, ``neighbour_valid`` ``(B, U, K)`` bool: the
        neighbour table.
    :param lookahead: ``(3,)`` the look-ahead distances, whole multiples of the first;
        ``route`` the fractions of the straight line to the slot where the terrain is
        probed, the multiples 1, 2, ... of its first entry (as :mod:`.observations`
        asserts for ``LOOKAHEAD`` and ``ROUTE``: the terrain along both lines comes from
        :func:`two_line_heights`, equal to Eq 1 point by point up to rounding).
    :param observed: ``(B, U)`` bool: a UAV without it (in a step: one that was no longer
        flying when it began) gets zeros, the idle observation, and costs no terrain
        probes; its state still enters its neighbours' observations.
    """
    n_envs, n_uavs = status.shape
    n_probe = lookahead.shape[0]
    # the probes as multiples of the first one (.observations checks that they are)
    look_unit = lookahead[0]
    n_look = round(lookahead[n_probe - 1] / look_unit)
    look_at = np.empty(n_probe, dtype=np.intp)
    for k in range(n_probe):
        look_at[k] = round(lookahead[k] / look_unit) - 1
    vel_rows = np.empty((n_envs, n_uavs, 3))  # scratch, a row per scenario
    eta_err_rows = np.empty((n_envs, n_uavs))
    look_rows = np.empty((n_envs, n_look))
    route_rows = np.empty((n_envs, route.shape[0]))
    for b in prange(n_envs):
        look_ground = look_rows[b]
        route_ground = route_rows[b]
        span_x = upper[b, 0, 0] - lower[b, 0, 0]
        span_y = upper[b, 0, 1] - lower[b, 0, 1]
        span_z = upper[b, 0, 2] - lower[b, 0, 2]
        diagonal = math.sqrt(span_x * span_x + span_y * span_y + span_z * span_z)
        horizon = limits[L_MAX_STEPS, b, 0] * limits[L_DT, b, 0]
        z_scale = 5.0 / span_z
        tan_climb = math.tan(limits[L_MAX_CLIMB, b, 0])
        t = time[b]
        for u in range(n_uavs):
            cos_g = math.cos(state[S_GAMMA, b, u])
            sin_g = math.sin(state[S_GAMMA, b, u])
            cos_p = math.cos(state[S_PSI, b, u])
            sin_p = math.sin(state[S_PSI, b, u])
            d0 = cos_g * cos_p
            d1 = cos_g * sin_p
            speed = state[S_SPEED, b, u]
            vel_rows[b, u, 0] = speed * d0
            vel_rows[b, u, 1] = speed * d1
            vel_rows[b, u, 2] = speed * sin_g
            t_c = 0.5 * (windows[b, u, 0] + windows[b, u, 1])
            eta_off = 0.0 if math.isnan(eta[b, u]) else eta[b, u] - t_c
            eta_err_rows[b, u] = eta_off / horizon
            if not observed[b, u]:
                for k in range(out.shape[2]):
                    out[b, u, k] = 0.0
                continue
            _own_features(b, u, pos, state, goals, windows, lower, limits, t, span_x, span_y,
                          span_z, diagonal, horizon, z_scale, cos_p, sin_p,
                          eta_err_rows[b, u], eta_off, out)
            _terrain_features(b, u, pos, goals, base_height, peaks, grids, lookahead, look_at,
                              look_unit, route, tan_climb, z_scale, d0, d1, sin_g,
                              look_ground, route_ground, out)
        two_v = 2.0 * limits[L_V_MAX, b, 0]
        for u in range(n_uavs):
            if observed[b, u]:
                _neighbour_features(b, u, pos, status, neighbours, neighbour_valid,
                                    vel_rows, eta_err_rows, span_x, span_y, span_z, two_v,
                                    out)


observe_parallel = _parallel_twin(observe, "observe_parallel")


# ---------------------------------------------------------------------- rewards


@kernel(inline="always")
def timing_error(early, late, lo, hi, centre):
    """The window potential's error of the arrival interval ``[early, late]``: its
    distance from ``t_c`` (``centre``) or from ``[lo, hi]``."""
    if centre:
        lo = hi = 0.5 * (lo + hi)
    return max(early - hi, 0.0) + max(lo - late, 0.0)


@kernel
def timing_errors(early, late, lo, hi, centre, out):
    """:func:`timing_error` of ``N`` intervals (all arrays ``(N,)``)."""
    for n in range(out.shape[0]):
        out[n] = timing_error(early[n], late[n], lo[n], hi[n], centre)


@kernel(inline="always")
def sync_potential(offset, member):
    """Mean of ``|o_i - o_j|`` over the pairs of members (0 with < 2 members); ``offset``
    of non-members may be anything, NaN included."""
    n_uavs = offset.shape[0]
    total = 0.0
    n = 0
    for i in range(n_uavs):
        if not member[i]:
            continue
        n += 1
        for j in range(n_uavs):
            if member[j]:
                total += abs(offset[i] - offset[j])
    return total / max(n * (n - 1), 1)  # each pair counted twice, in both orders


@kernel
def sync_potentials(offset, member, out):
    """:func:`sync_potential` of each row of ``offset``, ``member`` ``(B, U)``."""
    for b in range(offset.shape[0]):
        out[b] = sync_potential(offset[b], member[b])


@kernel(inline="always")
def _team_offsets(b, flags, floats, eta_prev, failed_before, windows, off_prev, off_new,
                  member):
    """The team potential's inputs of scenario ``b``: each UAV's offset of its estimated
    arrival from its own window's centre before (``off_prev``) and after the step
    (``off_new``; a UAV failing now keeps its last eta), and which UAVs count (``member``:
    not failed before the step), each ``(U,)`` out."""
    for u in range(member.shape[0]):
        member[u] = not failed_before[b, u]
        failed = flags[E_CRASHED, b, u] or flags[E_COLLIDED, b, u] or flags[
            E_OUT_OF_BOUNDS, b, u]
        centre = 0.5 * (windows[b, u, 0] + windows[b, u, 1])
        kept = eta_prev[b, u] if failed else floats[F_ETA, b, u]
        off_prev[u] = eta_prev[b, u] - centre
        off_new[u] = kept - centre


@kernel(inline="always")
def _window_part(b, u, flags, floats, state, eta_prev, windows, limits, t_new, g, inv_tau,
                 w_window, w_bonus, centre_target, speed_estimate):
    """The ``window`` part of UAV ``u`` of scenario ``b``, which flew and did not fail in
    the step: the window potential paid as ``g Phi' - Phi`` (its error from
    :func:`timing_error` of the arrival times it can still reach, or of its eta with
    ``speed_estimate``), plus the bonus on an arrival inside the window. ``t_new`` the
    clock after the step."""
    t_dt = limits[L_DT, b, 0]
    v_min = limits[L_V_MIN, b, 0]
    v_max = limits[L_V_MAX, b, 0]
    radius = limits[L_ARRIVAL_RADIUS, b, 0]
    lo = windows[b, u, 0]
    hi = windows[b, u, 1]
    arrived = flags[E_ARRIVED, b, u]
    eta_kept = floats[F_ETA, b, u]  # not failed now
    if speed_estimate:
        early_prev = late_prev = eta_prev[b, u]
        early_new = late_new = eta_kept
    else:  # the interval of arrival times reachable at admissible speeds
        left_prev = max(state[S_GOAL_DIST, b, u] - radius, 0.0)
        left_new = max(floats[S_GOAL_DIST, b, u] - radius, 0.0)
        early_prev = t_new - t_dt + left_prev / v_max
        late_prev = t_new - t_dt + left_prev / v_min
        if arrived:
            early_new = late_new = eta_kept
        else:
            early_new = t_new + left_new / v_max
            late_new = t_new + left_new / v_min
    err_prev = timing_error(early_prev, late_prev, lo, hi, centre_target)
    err_new = timing_error(early_new, late_new, lo, hi, centre_target)
    in_window = arrived and timing_error(eta_kept, eta_kept, lo, hi, False) == 0.0
    return w_window * (err_prev - g * err_new) * inv_tau + (
        w_bonus * (1.0 if in_window else 0.0))


@kernel
def reward_parts(flags, floats, state, eta_prev, failed_before, time, windows, limits,
                 weights, centre_target, speed_estimate):
    """The reward parts of :mod:`.rewards`, one line a part, into rows ``F_FIRST_PART +
    P_*`` of ``floats`` and their sum, in the parts' order, into its row ``F_REWARD``.

    :param flags: ``(len(FLAG_ROWS), B, U)`` the step's events (``E_ACTIVE`` ...
        ``E_OUT_OF_BOUNDS``); ``floats`` ``(len(FLOAT_ROWS), B, U)`` the step's output up
        to ``F_ETA``; ``state`` the state block before the step; ``eta_prev`` ``(B, U)``
        the estimated arrival times before it; ``failed_before`` ``(B, U)`` UAVs failed
        before it.
    :param time: ``(B,)`` the clock after the step; ``windows`` ``(B, U, 2)``; ``limits``
        the limit block.
    :param weights: ``(len(WEIGHTS),)`` rows :data:`.layouts.WEIGHTS`.
    :param centre_target, speed_estimate: ``RewardWeights.window_target == "centre"``,
        ``window_estimate == "speed"``.
    """
    g = weights[W_SHAPING_GAMMA]
    n_envs, n_uavs = failed_before.shape
    off_prev_rows = np.empty((n_envs, n_uavs))  # scratch, a row per scenario
    off_new_rows = np.empty((n_envs, n_uavs))
    member_rows = np.empty((n_envs, n_uavs), dtype=np.bool_)
    for b in prange(n_envs):
        t_dt = limits[L_DT, b, 0]
        inv_step = 1.0 / (limits[L_V_MAX, b, 0] * t_dt)
        inv_tau = 1.0 / (weights[W_TIME_SCALE] * t_dt)
        lim_h = limits[L_MIN_HEIGHT, b, 0]
        lim_s = limits[L_SAFE_DISTANCE, b, 0] * (1.0 + weights[W_SEPARATION_MARGIN])
        # the team potential on the offsets from each UAV's own window centre
        off_prev = off_prev_rows[b]
        off_new = off_new_rows[b]
        member = member_rows[b]
        _team_offsets(b, flags, floats, eta_prev, failed_before, windows, off_prev, off_new,
                      member)
        psi_delta = g * sync_potential(off_new, member) - sync_potential(off_prev, member)
        sync = -(weights[P_SYNC] * psi_delta) * inv_tau
        for u in range(n_uavs):
            act = 1.0 if flags[E_ACTIVE, b, u] else 0.0
            failed = flags[E_CRASHED, b, u] or flags[E_COLLIDED, b, u] or flags[
                E_OUT_OF_BOUNDS, b, u]
            timed = flags[E_ACTIVE, b, u] and not failed
            clear_v = min(max(lim_h - floats[F_STEP_CLEARANCE, b, u], 0.0) / max(lim_h, 1e-12),
                          1.0)
            sep_v = min(max(lim_s - floats[F_STEP_SEPARATION, b, u], 0.0) / max(lim_s, 1e-12),
                        1.0)
            window = 0.0
            if timed:
                window = _window_part(b, u, flags, floats, state, eta_prev, windows, limits,
                                      time[b], g, inv_tau, weights[P_WINDOW],
                                      weights[W_WINDOW_BONUS], centre_target,
                                      speed_estimate)
            floats[F_FIRST_PART + P_PROGRESS, b, u] = weights[P_PROGRESS] * (
                state[S_GOAL_DIST, b, u] - g * floats[S_GOAL_DIST, b, u]) * inv_step * act
            floats[F_FIRST_PART + P_STEP_COST, b, u] = (
                -weights[P_STEP_COST] * limits[L_FITNESS_RATE, b, 0]
                * floats[F_STEP_LENGTH, b, u] * inv_step)
            floats[F_FIRST_PART + P_CLEARANCE, b, u] = -weights[P_CLEARANCE] * clear_v * act
            floats[F_FIRST_PART + P_SEPARATION, b, u] = -weights[P_SEPARATION] * sep_v
            floats[F_FIRST_PART + P_CRASH, b, u] = -weights[P_CRASH] * (
                1.0 if failed else 0.0)
            floats[F_FIRST_PART + P_ARRIVAL, b, u] = weights[P_ARRIVAL] * (
                1.0 if flags[E_ARRIVED, b, u] else 0.0)
            floats[F_FIRST_PART + P_WINDOW, b, u] = window
            floats[F_FIRST_PART + P_SYNC, b, u] = sync * (1.0 if timed else 0.0)
            # the sum in the parts' order
            acc = floats[F_FIRST_PART, b, u]
            for k in range(F_FIRST_PART + 1, F_END_PARTS):
                acc += floats[k, b, u]
            floats[F_REWARD, b, u] = acc


reward_parts_parallel = _parallel_twin(reward_parts, "reward_parts_parallel")


# ---------------------------------------------------------------------- the whole step

@kernel
def step_env(actions, goals, windows, lower, upper, base_height, peaks, grids, limits,
             neighbours,
             neighbour_valid, lookahead, route, weights, any_waiver, centre_target,
             speed_estimate,
             pos, state, status, time, steps, eta,
             new_pos, floats, flags, new_status, new_time, new_steps, truncated, obs):
    """One call for all of :meth:`~uav_timewindow_env.BatchedEnv.step` after the action
    check: :func:`step_world`, :func:`estimated_arrival` of the new state,
    :func:`reward_parts` and :func:`observe`, in that order, on the serial kernels (one
    dispatch instead of four, and few arguments: at ``B = 1`` each costs; the numbers
    are theirs).

    The blocks, their rows named in :mod:`.layouts`: ``limits`` ``(len(LIMITS), B, 1)``
    (``L_*``); ``state`` ``(>= len(STATE_ROWS), B, U)`` the float state before the step
    (``S_*``), ``eta`` the estimated arrival times before it. Out: ``floats``
    ``(len(FLOAT_ROWS), B, U)``: the state after the step, the step's own rows, ``eta``,
    the reward and the reward parts after it (``S_*``, ``F_*``); ``flags``
    ``(len(FLAG_ROWS), B, U)`` the step's events (``E_*``).

    :returns: whether every action is finite; ``False`` (with the outputs not written)
        as soon as one is not, so that the caller's action check costs nothing more.
    """
    n_envs, n_uavs = status.shape
    for b in range(n_envs):
        for u in range(n_uavs):
            for k in range(3):
                if not math.isfinite(actions[b, u, k]):
                    return False
    failed_before = np.empty((n_envs, n_uavs), dtype=np.bool_)
    for b in range(n_envs):
        for u in range(n_uavs):
            code = status[b, u]
            failed_before[b, u] = CRASHED <= code <= OUT_OF_BOUNDS
    step_world(actions, goals, lower, upper, base_height, peaks, grids, limits, any_waiver,
               pos, state, status, time, steps,
               new_pos, floats, flags, new_status, new_time, new_steps, truncated)
    estimated_arrival(new_time, floats[S_GOAL_DIST], limits[L_ARRIVAL_RADIUS],
                      floats[S_SPEED], new_status, floats[S_ARRIVAL_TIME], floats[F_ETA])
    reward_parts(flags, floats, state, eta, failed_before, new_time, windows, limits,
                 weights, centre_target, speed_estimate)
    for b in range(n_envs):
        for u in range(n_uavs):
            ended = (flags[E_ARRIVED, b, u] or flags[E_CRASHED, b, u]
                     or flags[E_COLLIDED, b, u] or flags[E_OUT_OF_BOUNDS, b, u])
            flags[E_TERMINATED, b, u] = ended
            flags[E_TRUNCATED, b, u] = flags[E_ACTIVE, b, u] and not ended and truncated[b]
    observe(floats[F_ETA], new_pos, floats, new_status, new_time, goals, windows, lower,
            upper, base_height, peaks, grids, limits, neighbours, neighbour_valid, lookahead,
            route,
            flags[E_ACTIVE], obs)  # observed: the UAVs that flew
    return True


step_env_parallel = _parallel_twin(step_env, "step_env_parallel", {
    "step_world": step_world_parallel, "reward_parts": reward_parts_parallel,
    "observe": observe_parallel})
