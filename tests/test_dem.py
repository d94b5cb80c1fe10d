"""The ``dem`` task's terrain (:mod:`uav_timewindow_env.dem`): bilinear interpolation of an
elevation grid in the kernels, by hand and against the numpy oracle, matplotlib's sample
grid as the source, and the planners' path cost reading the same terrain."""

from __future__ import annotations

import builtins
import math

import numpy as np
import pytest
from conftest import build_scenario
from numpy_oracle import terrain_height as oracle_terrain_height

import uav_timewindow_env as U
from uav_timewindow_env.dem import DEM_SAMPLE, DEMConfig, load_dem
from uav_timewindow_env.terrain import Terrain, grid_block, terrain_height

# nodes (x, y): (0, 0) 0, (10, 0) 10, (0, 10) 20, (10, 10) 40
SQUARE = Terrain(base_height=0.0, peaks=np.zeros((0, 5)), grid=np.array([[0.0, 10.0],
                                                                          [20.0, 40.0]]),
                 grid_origin=(0.0, 0.0), grid_spacing=(10.0, 10.0))


@pytest.mark.parametrize(("x", "y", "z"), [
    (0.0, 0.0, 0.0), (10.0, 0.0, 10.0), (0.0, 10.0, 20.0), (10.0, 10.0, 40.0),  # nodes
    (5.0, 0.0, 5.0),  # along the low edge: halfway from 0 to 10
    (0.0, 5.0, 10.0),  # along x = 0: halfway from 0 to 20
    (5.0, 5.0, 17.5),  # (0 + 10) / 2 and (20 + 40) / 2 = 5 and 30, halfway: 17.5
    # fx = 0.25, fy = 0.75: low 0 * 0.75 + 10 * 0.25 = 2.5, high 20 * 0.75 + 40 * 0.25 = 25,
    # 2.5 * 0.25 + 25 * 0.75 = 19.375
    (2.5, 7.5, 19.375),
    (-5.0, 20.0, 20.0), (30.0, -3.0, 10.0),  # outside: clamped to the nearest edge point
    (7.0, 30.0, 34.0),  # clamped y = 10: 20 * 0.3 + 40 * 0.7 = 34
])
def test_bilinear_by_hand(x, y, z):
    assert SQUARE.height(np.array([x]), np.array([y]))[0] == pytest.approx(z, abs=1e-12)


def test_grid_adds_to_the_peaks_and_the_base():
    peak = np.array([[5.0, 5.0, 3.0, 2.0, 2.0]])
    both = Terrain(base_height=1.5, peaks=peak, grid=SQUARE.grid, grid_origin=(0.0, 0.0),
                   grid_spacing=(10.0, 10.0))
    # at (5, 5): base 1.5, the peak's full height 3 at its centre, the grid's 17.5
    assert both.height(np.array([5.0]), np.array([5.0]))[0] == pytest.approx(22.0, abs=1e-12)


def test_the_sample_grid_at_its_nodes_and_a_cell_centre_by_hand():
    elevation = load_dem()
    assert elevation.shape == (344, 403)
    assert (elevation.min(), elevation.max()) == (236.0, 1076.0)
    # the task's window 64 x 64 in the box: nodes 100 / 63 apart; take the unrotated
    # window at row 100, column 200 with relief 1 (heights (e - min) / (max - min))
    sub = elevation[100:164, 200:264]
    unit = (sub - sub.min()) / (sub.max() - sub.min())
    t = Terrain(base_height=0.0, peaks=np.zeros((0, 5)), grid=unit,
                grid_origin=(0.0, 0.0), grid_spacing=(100 / 63, 100 / 63))
    d = 100 / 63
    # node (row 10, column 20) lies at x = 20 d, y = 10 d
    assert t.height(np.array([20 * d]), np.array([10 * d]))[0] == pytest.approx(
        unit[10, 20], abs=1e-12)
    # the centre of the cell right of and above it: the mean of its 4 nodes
    want = (unit[10, 20] + unit[10, 21] + unit[11, 20] + unit[11, 21]) / 4
    assert t.height(np.array([20.5 * d]), np.array([10.5 * d]))[0] == pytest.approx(
        want, abs=1e-12)


def test_the_kernels_match_the_oracle_on_dem_terrains():
    rng = np.random.default_rng(5)
    cfg = U.make_config("dem")
    for _ in range(5):
        s = cfg.sample(rng)
        t = s.terrain
        x, y = rng.uniform(-20, 120, (2, 500))
        got = t.height(x, y)
        want = oracle_terrain_height(x[None], y[None], t.base_height, t.peaks[None],
                                     t._kernel_grid)[0]
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    # the batched form, and two grids of different sizes padded into one block
    a = grid_block(SQUARE.grid, (0.0, 0.0), (10.0, 10.0))
    b = grid_block(np.arange(12.0).reshape(3, 4), (5.0, 5.0), (2.0, 3.0))
    grids = np.zeros((2, 4, 6))
    grids[0, :3, :6] = a[0]
    grids[1, :4, :6] = b[0]
    xy = rng.uniform(-5, 20, (2, 2, 50))
    peaks = np.zeros((2, 1, 5))
    peaks[..., 3:] = 1.0
    got = terrain_height(xy[0], xy[1], np.zeros(2), peaks, grids)
    want = oracle_terrain_height(xy[0], xy[1], np.zeros(2), peaks, grids)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_two_line_heights_add_the_grid():
    from uav_timewindow_env.kernels import two_line_heights

    block = grid_block(SQUARE.grid, (0.0, 0.0), (10.0, 10.0))
    peaks = np.array([[5.0, 5.0, 3.0, 2.0, 2.0]])
    u, w = np.empty(3), np.empty(2)
    two_line_heights(0.0, 0.0, 2.5, 2.5, 2.5, 7.5, 1.0, peaks, block, 0, u, w)
    m = np.arange(1, 4)
    want_u = oracle_terrain_height(m * 2.5, m * 2.5, 1.0, peaks, block[0])
    want_w = oracle_terrain_height(m[:2] * 2.5, m[:2] * 7.5, 1.0, peaks, block[0])
    np.testing.assert_allclose(u, want_u, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(w, want_w, rtol=1e-13, atol=1e-13)


def test_dem_episodes_keep_starts_and_slots_clear():
    cfg = U.make_config("dem")
    for k in range(10):
        s = cfg.sample(np.random.default_rng(k))
        hi = s.terrain.grid.max()
        assert 25.0 <= hi <= 50.0 and s.terrain.grid.min() == 0.0
        for pts in (s.starts, s.goals):
            ground = s.terrain.height(pts[:, 0], pts[:, 1])
            assert (pts[:, 2] - ground >= s.limits.min_height).all()


def test_dem_draws_are_fixed_by_the_seed_and_vary():
    cfg = U.make_config("dem")
    a = cfg.sample(np.random.default_rng(3))
    assert a.terrain == cfg.sample(np.random.default_rng(3)).terrain
    assert a.terrain != cfg.sample(np.random.default_rng(4)).terrain


def test_without_matplotlib_the_error_names_the_extra(monkeypatch):
    real_import = builtins.__import__

    def no_matplotlib(name, *args, **kwargs):
        if name.split(".")[0] == "matplotlib":
            raise ImportError("No module named 'matplotlib'")
        return real_import(name, *args, **kwargs)

    load_dem.cache_clear()
    monkeypatch.setattr(builtins, "__import__", no_matplotlib)
    try:
        with pytest.raises(ImportError, match=r"uav-timewindow\[plot\]"):
            load_dem(DEM_SAMPLE)
    finally:
        monkeypatch.undo()
        load_dem.cache_clear()


def test_bad_dem_settings_are_refused_naming_them():
    with pytest.raises(ValueError, match="window"):
        DEMConfig(window=1)
    with pytest.raises(ValueError, match="relief_range"):
        DEMConfig(relief_range=(0.0, 5.0))
    with pytest.raises(ValueError, match="source"):
        DEMConfig(source="elevation.tif")
    with pytest.raises(ValueError, match="larger than the 344 x 403 grid"):
        U.make_config("dem", terrain=DEMConfig(window=400)).sample(np.random.default_rng(0))
    with pytest.raises(ValueError, match="n_peaks"):
        U.make_config("dem", n_peaks=3)
    with pytest.raises(ValueError, match="at least 2 x 2"):
        Terrain(base_height=0.0, peaks=np.zeros((0, 5)), grid=np.zeros((1, 5)))


def test_the_planners_cost_reads_the_same_terrain():
    from baselines.planning.problem import PathProblem

    # one UAV at z = 30 straight over a ridge: a 3 x 3 grid 50 apart, 40 at the centre
    # node, 0 elsewhere; along y = 50 (fy = 0) the ground is 40 (1 - |x - 50| / 50)
    grid = np.zeros((3, 3))
    grid[1, 1] = 40.0
    ridge = Terrain(base_height=0.0, peaks=np.zeros((0, 5)), grid=grid,
                    grid_origin=(0.0, 0.0), grid_spacing=(50.0, 50.0))
    s = build_scenario([[10.0, 50.0, 30.0]], [[90.0, 50.0, 30.0]], terrain=ridge)
    p = PathProblem(s, n_waypoints=1, samples_per_segment=4)
    c = p.evaluate(0, np.array([[50.0, 50.0, 30.0]]))
    expected = 0.0
    for x0, x1 in ((10.0, 50.0), (50.0, 90.0)):
        for f in (0.25, 0.5, 0.75, 1.0):
            x = x0 + f * (x1 - x0)
            ground = 40.0 * (1.0 - abs(x - 50.0) / 50.0)
            assert s.terrain.height(np.array([x]), np.array([50.0]))[0] == pytest.approx(
                ground, abs=1e-12)
            expected += max(0.0, 5.0 - (30.0 - ground))
    # x = 40, 50, 60: ground 32, 40, 32, violations 7, 15, 7 (29 over 8 samples, / 4)
    assert expected == pytest.approx(29.0)
    assert c.terrain[0] == pytest.approx(expected / 4)
    assert c.terrain[0] > 0
    # its ground bound lies above the terrain everywhere in the box
    b = p._ground_bound
    x, y = np.random.default_rng(0).uniform(0, 100, (2, 2000))
    cells = (np.floor(x * b.slope[0] + b.shift[0]) * (b.cells + 2)
             + np.floor(y * b.slope[1] + b.shift[1])).astype(int)
    assert (b.bound[cells] >= s.terrain.height(x, y)).all()
    assert math.isfinite(c.total[0])
