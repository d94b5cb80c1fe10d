"""Terrain: Eq 1 (usual Gaussian-hill form), hand-computed, and random terrain drawing."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from uav_timewindow_env import BatchedCore, Terrain, TerrainConfig, make_config


def two_peaks() -> Terrain:
    # rows (x_j, y_j, h_j, sx_j, sy_j)
    return Terrain(
        base_height=2.0,
        peaks=np.array([[30.0, 40.0, 25.0, 8.0, 4.0], [70.0, 60.0, 40.0, 5.0, 10.0]]),
    )


def test_one_peak_at_centre_and_one_spread_away():
    t = Terrain(base_height=3.0, peaks=np.array([[50.0, 50.0, 30.0, 10.0, 5.0]]))
    assert t.n_peaks == 1
    assert float(t.height(50.0, 50.0)) == pytest.approx(33.0, abs=1e-12)
    # one spread away along x, and along y: h0 + h / e
    assert float(t.height(60.0, 50.0)) == pytest.approx(3.0 + 30.0 * math.exp(-1.0), abs=1e-12)
    assert float(t.height(40.0, 50.0)) == pytest.approx(3.0 + 30.0 * math.exp(-1.0), abs=1e-12)
    assert float(t.height(50.0, 55.0)) == pytest.approx(3.0 + 30.0 * math.exp(-1.0), abs=1e-12)
    # one spread along both axes: h0 + h / e^2
    assert float(t.height(60.0, 45.0)) == pytest.approx(3.0 + 30.0 * math.exp(-2.0), abs=1e-12)
    # two spreads along x: h0 + h e^-4
    assert float(t.height(70.0, 50.0)) == pytest.approx(3.0 + 30.0 * math.exp(-4.0), abs=1e-12)


def test_two_peaks_sum_at_points():
    t = two_peaks()
    pts = [(30.0, 40.0), (70.0, 60.0), (38.0, 44.0), (75.0, 50.0), (0.0, 0.0), (50.0, 50.0)]
    for x, y in pts:
        want = 2.0
        want += 25.0 * math.exp(-(((x - 30.0) / 8.0) ** 2) - ((y - 40.0) / 4.0) ** 2)
        want += 40.0 * math.exp(-(((x - 70.0) / 5.0) ** 2) - ((y - 60.0) / 10.0) ** 2)
        assert float(t.height(x, y)) == pytest.approx(want, rel=1e-12, abs=1e-12)
    # spot values: the peaks are far apart so each centre is about h0 + h_j
    assert float(t.height(30.0, 40.0)) == pytest.approx(27.0, abs=1e-6)
    assert float(t.height(70.0, 60.0)) == pytest.approx(42.0, abs=1e-6)


def test_height_vectorised_shapes():
    t = two_peaks()
    xs = np.array([[30.0, 70.0, 10.0], [38.0, 75.0, 0.0]])
    ys = np.array([[40.0, 60.0, 10.0], [44.0, 50.0, 0.0]])
    h = t.height(xs, ys)
    assert h.shape == (2, 3)
    for idx in np.ndindex(xs.shape):
        assert h[idx] == pytest.approx(float(t.height(xs[idx], ys[idx])), rel=1e-13)
    # broadcasting a row of x against a column of y
    hb = t.height(np.array([30.0, 70.0]), np.array([[40.0], [60.0]]))
    assert hb.shape == (2, 2)
    assert hb[0, 0] == pytest.approx(27.0, abs=1e-6)
    assert hb[1, 1] == pytest.approx(42.0, abs=1e-6)


def test_height_of_a_1d_row_is_the_broadcast_path_to_the_bit():
    # 1-D x and y of one shape take a shortcut to the kernel; the numbers are the same
    t = two_peaks()
    rng = np.random.default_rng(3)
    x, y = rng.uniform(0.0, 100.0, (2, 37))
    row = t.height(x, y)
    assert row.shape == (37,)
    assert np.array_equal(row, t.height(x[:, None], y[:, None])[:, 0])
    assert np.array_equal(t.height(x[::2], y[::2]), row[::2])  # strided views too


def test_two_line_heights_by_hand_and_far_from_the_peak():
    from uav_timewindow_env.kernels import two_line_heights

    # one peak of height 10 and spread 1 at the origin, base 2: from (-2, 0) in steps of
    # (1, 0) the points x = -1, 0, 1, 2 give 2 + 10 e^-1, 12, 2 + 10 e^-1, 2 + 10 e^-4;
    # in steps of (0, 0.5): y = 0.5, 1, 1.5 at x = -2 give 2 + 10 e^-(4 + y^2)
    peaks = np.array([[0.0, 0.0, 10.0, 1.0, 1.0]])
    u, w = np.empty(4), np.empty(3)
    none = np.zeros((1, 1, 6))  # the grid block of no grid
    two_line_heights(-2.0, 0.0, 1.0, 0.0, 0.0, 0.5, 2.0, peaks, none, 0, u, w)
    e = math.exp
    assert u == pytest.approx([2 + 10 * e(-1), 12.0, 2 + 10 * e(-1), 2 + 10 * e(-4)],
                              rel=1e-14, abs=0)
    assert w == pytest.approx([2 + 10 * e(-(4 + y * y)) for y in (0.5, 1.0, 1.5)],
                              rel=1e-14, abs=0)
    # far from the peak (exponents up to 1.3e4: past _FACTOR_LIMIT, one exp a point):
    # from (-30, 0) in steps of (10, 0) the points x = -20, -10, 0, 10
    u = np.empty(4)
    two_line_heights(-30.0, 0.0, 10.0, 0.0, 0.0, 0.0, 2.0, peaks, none, 0, u, np.empty(0))
    assert u.tolist() == [2 + 10 * e(-400.0), 2 + 10 * e(-100.0), 12.0, 2 + 10 * e(-100.0)]


def test_flat_terrain_is_base_everywhere():
    t = Terrain(base_height=0.0, peaks=np.zeros((0, 5)))
    assert t.n_peaks == 0
    h = t.height(np.linspace(0, 100, 7), np.linspace(100, 0, 7))
    assert np.array_equal(h, np.zeros(7))
    t2 = Terrain(base_height=-4.5, peaks=np.zeros((0, 5)))
    assert np.all(t2.height(np.array([1.0, 99.0]), np.array([3.0, 7.0])) == -4.5)


def test_core_height_matches_hand_values_with_padded_peaks(make_scenario):
    # two slots with different peak counts: the one-peak terrain is padded in the core
    t1 = Terrain(base_height=1.0, peaks=np.array([[50.0, 50.0, 20.0, 10.0, 10.0]]))
    t2 = two_peaks()
    s1 = make_scenario([[10.0, 10.0, 20.0]], [[90.0, 90.0, 20.0]], terrain=t1)
    s2 = make_scenario([[10.0, 10.0, 20.0]], [[90.0, 90.0, 20.0]], terrain=t2)
    core = BatchedCore([s1, s2])
    x = np.array([[50.0, 60.0], [30.0, 70.0]])
    y = np.array([[50.0, 50.0], [40.0, 60.0]])
    h = core.height(x, y)
    assert h[0, 0] == pytest.approx(21.0, abs=1e-12)
    assert h[0, 1] == pytest.approx(1.0 + 20.0 * math.exp(-1.0), abs=1e-12)
    assert h[1, 0] == pytest.approx(float(t2.height(30.0, 40.0)), abs=1e-12)
    assert h[1, 1] == pytest.approx(float(t2.height(70.0, 60.0)), abs=1e-12)


def test_terrain_arrays_read_only_and_equality_and_pickle():
    t = two_peaks()
    with pytest.raises(ValueError):
        t.peaks[0, 0] = 1.0
    same = Terrain(base_height=2.0, peaks=t.peaks.copy())
    other = Terrain(base_height=2.0, peaks=t.peaks[:1].copy())
    assert t == same
    assert t != other
    back = pickle.loads(pickle.dumps(t))
    assert back == t
    assert float(back.height(38.0, 44.0)) == float(t.height(38.0, 44.0))


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
@pytest.mark.parametrize("preset", ["paper", "random"])
def test_sampled_terrain_respects_config_and_keeps_clear(seed, preset):
    cfg = make_config(preset)
    tc = cfg.terrain
    s = cfg.sample(np.random.default_rng(seed))
    peaks = s.terrain.peaks
    assert peaks.shape == (tc.n_peaks, 5)
    assert s.terrain.base_height == tc.base_height
    lo = np.array(cfg.lower[:2]) + tc.margin
    hi = np.array(cfg.upper[:2]) - tc.margin
    assert np.all(peaks[:, :2] >= lo) and np.all(peaks[:, :2] <= hi)
    assert np.all(peaks[:, 2] >= tc.height_range[0]) and np.all(peaks[:, 2] <= tc.height_range[1])
    assert np.all(peaks[:, 3:] >= tc.spread_range[0]) and np.all(peaks[:, 3:] <= tc.spread_range[1])
    # the terrain stays min_height below every start and slot, at the point and around it
    angles = np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False)
    for p in np.concatenate([s.starts, s.goals]):
        for r in (0.0, 0.5 * tc.keep_clear_radius, tc.keep_clear_radius):
            xs = p[0] + r * np.cos(angles)
            ys = p[1] + r * np.sin(angles)
            assert np.all(s.terrain.height(xs, ys) <= p[2] - cfg.limits.min_height + 1e-9)


def test_n_peaks_override_and_zero_peaks():
    s = make_config("paper", n_peaks=2).sample(np.random.default_rng(5))
    assert s.terrain.n_peaks == 2
    s0 = make_config("paper", n_peaks=0).sample(np.random.default_rng(5))
    assert s0.terrain.n_peaks == 0
    assert np.all(s0.terrain.height(np.array([50.0, 20.0]), np.array([50.0, 70.0])) == 0.0)


def test_terrain_sampling_is_deterministic_per_seed():
    tc = TerrainConfig(n_peaks=4)
    keep = np.array([[10.0, 10.0, 10.0], [90.0, 90.0, 10.0]])
    lower, upper = np.zeros(3), np.full(3, 100.0)
    a = tc.sample(np.random.default_rng(11), lower, upper, keep, 5.0)
    b = tc.sample(np.random.default_rng(11), lower, upper, keep, 5.0)
    c = tc.sample(np.random.default_rng(12), lower, upper, keep, 5.0)
    assert a == b
    assert a != c


def one_by_one(tc: TerrainConfig, rng, lower, upper, keep, min_height):
    """The draw as TerrainConfig.sample did it before its tries moved into a kernel: each
    try drawn by its own Generator.uniform calls. ``(peaks, None)`` or ``(None, the index
    of the peak that found no place)``."""
    from uav_timewindow_env.terrain import _clear_probes, terrain_height

    probes = _clear_probes(keep, tc.keep_clear_radius)
    ceiling = np.repeat(keep[:, 2] - min_height, probes.shape[1])
    px, py = probes[..., 0].reshape(-1), probes[..., 1].reshape(-1)
    current = np.full(px.shape, tc.base_height)
    lo_xy, hi_xy = lower[:2] + tc.margin, upper[:2] - tc.margin
    accepted = []
    for j in range(tc.n_peaks):
        for _ in range(tc.max_tries):
            centre = rng.uniform(lo_xy, hi_xy)
            height = rng.uniform(*tc.height_range)
            spread = rng.uniform(tc.spread_range[0], tc.spread_range[1], size=2)
            row = np.array([centre[0], centre[1], height, spread[0], spread[1]])
            bump = terrain_height(px, py, 0.0, row[None, :])
            if np.all(current + bump <= ceiling):
                current = current + bump
                accepted.append(row)
                break
        else:
            return None, j
    return np.array(accepted).reshape(-1, 5), None


@pytest.mark.parametrize("tc", [
    TerrainConfig(),
    TerrainConfig(n_peaks=0),
    # crowded: many rejected tries (the kernel runs out of drawn numbers and draws more)
    TerrainConfig(n_peaks=12, height_range=(40.0, 90.0), spread_range=(8.0, 16.0),
                  keep_clear_radius=15.0),
    # impossible within max_tries: fails, at the same peak
    TerrainConfig(n_peaks=30, height_range=(200.0, 300.0), spread_range=(30.0, 40.0),
                  max_tries=7),
])
def test_sampling_equals_one_try_at_a_time_and_leaves_the_generator_alike(tc):
    keep = np.array([[10.0, 10.0, 10.0], [90.0, 90.0, 12.0], [50.0, 50.0, 50.0],
                     [30.0, 70.0, 25.0]])
    lower, upper = np.zeros(3), np.full(3, 100.0)
    for seed in range(25):
        ours, ref = np.random.default_rng(seed), np.random.default_rng(seed)
        want, failed = one_by_one(tc, ref, lower, upper, keep, 5.0)
        if failed is None:
            got = tc.sample(ours, lower, upper, keep, 5.0)
            assert got.peaks.tobytes() == want.tobytes()  # bit for bit
        else:
            with pytest.raises(RuntimeError, match=f"could not place peak {failed + 1} of"):
                tc.sample(ours, lower, upper, keep, 5.0)
        assert ours.bit_generator.state == ref.bit_generator.state
        assert ours.random() == ref.random()


@pytest.mark.parametrize(
    "peaks, match",
    [
        ([[50.0, 50.0, -1.0, 5.0, 5.0]], "peak heights must be >= 0"),
        ([[50.0, 50.0, 10.0, 0.0, 5.0]], "peak spreads must be > 0"),
        ([[50.0, 50.0, 10.0, 5.0]], "peaks must have shape"),
        ([[50.0, np.nan, 10.0, 5.0, 5.0]], "peaks must be finite"),
    ],
)
def test_bad_terrain_rejected(peaks, match):
    with pytest.raises(ValueError, match=match):
        Terrain(base_height=0.0, peaks=np.array(peaks))


def test_pickles_hold_the_fields_only_and_older_ones_load():
    t = two_peaks()
    blob = pickle.dumps(t)
    back = pickle.loads(blob)
    assert back == t and not back.peaks.flags.writeable
    assert np.array_equal(back.height(np.array([30.0, 50.0]), np.array([40.0, 50.0])),
                          t.height(np.array([30.0, 50.0]), np.array([40.0, 50.0])))
    assert set(t.__getstate__()) == {"base_height", "peaks"}
    # the state of a Terrain pickled before the kernel arrays existed: its fields only
    old = Terrain.__new__(Terrain)
    old.__setstate__({"base_height": 2.0, "peaks": t.peaks})
    assert float(old.height(30.0, 40.0)) == float(t.height(30.0, 40.0))
