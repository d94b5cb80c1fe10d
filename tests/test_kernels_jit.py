"""The kernels as plain Python (``NUMBA_DISABLE_JIT=1``), the on-disk cache of their
compiled code and a read-only install, each in fresh processes."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import uav_timewindow_env as U

# a few steps of the PettingZoo env with seeded random actions; saves what it saw
EPISODE = """
import sys
import numpy as np
import pytest
import uav_timewindow_env as U
env = U.parallel_env(preset="paper")
obs, _ = env.reset(seed=3)
rng = np.random.default_rng(3)
seen = {"obs0": np.stack([obs[a] for a in env.possible_agents])}
for k in range(6):
    acts = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents}
    obs, rew, *_ = env.step(acts)
    seen[f"obs{k + 1}"] = np.stack([obs[a] for a in sorted(obs)])
    seen[f"rew{k + 1}"] = np.array([rew[a] for a in sorted(rew)])
    seen[f"pos{k + 1}"] = env.core.pos.copy()
np.savez(sys.argv[1], **seen)
print("COMPILED", hasattr(U.kernels.step_world, "py_func"))
"""

# which kernels this process compiled and which it loaded from the cache
CACHE_STATS = """
import json
import numpy as np
import pytest
import uav_timewindow_env as U
from uav_timewindow_env import kernels
from numba.core.registry import CPUDispatcher
rng = np.random.default_rng(0)
env = U.BatchedEnv([U.make_config("random").sample(rng) for _ in range(2)])
env.step(rng.uniform(-1, 1, (2, 4, 3)))
stats = {}
for name in dir(kernels):
    f = getattr(kernels, name)
    if isinstance(f, CPUDispatcher):
        s = f.stats
        stats[name] = [sum(s.cache_hits.values()), sum(s.cache_misses.values())]
print("STATS", json.dumps(stats))
"""


def run(code: str, *args: str, **env: str) -> str:
    res = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                         timeout=600, env={**os.environ, **env})
    assert res.returncode == 0, res.stderr
    return res.stdout


def test_kernels_run_as_python_with_jit_disabled(tmp_path):
    assert "COMPILED True" in run(EPISODE, str(tmp_path / "jit.npz"))
    assert "COMPILED False" in run(EPISODE, str(tmp_path / "python.npz"),
                                   NUMBA_DISABLE_JIT="1")
    jit = np.load(tmp_path / "jit.npz")
    python = np.load(tmp_path / "python.npz")
    assert sorted(jit.files) == sorted(python.files)
    for name in jit.files:
        np.testing.assert_allclose(python[name], jit[name], rtol=0, atol=1e-12, err_msg=name)


def test_second_start_compiles_nothing(tmp_path):
    cache = str(tmp_path / "numba_cache")

    def stats() -> dict[str, list[int]]:
        out = run(CACHE_STATS, NUMBA_CACHE_DIR=cache)
        return json.loads(out.split("STATS", 1)[1])

    first = stats()
    assert first["step_env"] == [0, 1]  # compiled, then written to the cache
    assert any(p.endswith(".nbi") for _, _, files in os.walk(cache) for p in files)
    second = stats()
    assert sum(miss for _, miss in second.values()) == 0, second  # nothing compiled
    # what a scenario draw, BatchedEnv() and a step call from Python (step_env calls the world
    # step, eta, reward and observation kernels inside its compiled code)
    for name in ("step_env", "estimated_arrival", "terrain_heights", "place_peaks"):
        assert second[name] == [1, 0], (name, second)


# import and fly a few steps; say where the package came from and what numba cached
READ_ONLY = """
import warnings
warnings.simplefilter("always")
import numpy as np
import pytest
import uav_timewindow_env as U
env = U.parallel_env(preset="paper")
env.reset(seed=1)
total = 0.0
for _ in range(5):
    if env.agents:
        total += sum(env.step({a: np.full(3, 0.1, np.float32) for a in env.agents})[1].values())
print("FROM", U.__file__)
print("CACHED", U.kernel_cache.cache_enabled())
print("TOTAL", repr(total))
"""


def _read_only_copy(tmp_path):
    """The package copied to ``tmp_path/site`` and made unwritable: ``chmod a-w``, and a
    regular file where numba's in-tree cache (``__pycache__``) would go, which stops
    root too (root ignores the mode bits)."""
    site = tmp_path / "site"
    package = site / "uav_timewindow_env"
    shutil.copytree(Path(U.__file__).parent, package,
                    ignore=shutil.ignore_patterns("__pycache__"))
    (package / "__pycache__").write_text("not a directory\n")
    for path in [package, *package.iterdir()]:
        path.chmod(path.stat().st_mode & ~0o222)
    return site, package


def _restore(package):
    for path in [package, *package.iterdir()]:
        path.chmod(path.stat().st_mode | 0o200)


def _run_from(site, **env):
    base = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    res = subprocess.run([sys.executable, "-c", READ_ONLY], capture_output=True, text=True,
                         timeout=600, cwd=site, env={**base, "PYTHONPATH": str(site), **env})
    assert res.returncode == 0, res.stderr
    return res.stdout, res.stderr


def test_a_read_only_install_caches_in_the_user_cache_dir_or_not_at_all(tmp_path):
    site, package = _read_only_copy(tmp_path)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    try:
        # the package dir is not writable: numba caches in the user's cache directory
        user = tmp_path / "user_cache"
        out, _ = _run_from(site, XDG_CACHE_HOME=str(user))
        assert f"FROM {package / '__init__.py'}" in out
        assert "CACHED True" in out
        assert any(p.endswith(".nbi") for _, _, files in os.walk(user) for p in files)
        assert sorted(p.name for p in package.iterdir() if p.suffix in (".nbi", ".nbc")) == []
        # nothing writable at all: the kernels compile without a cache, with a warning
        out2, err2 = _run_from(site, XDG_CACHE_HOME=str(blocker / "cache"),
                               HOME=str(blocker / "home"))
        assert "CACHED False" in out2
        assert "numba cannot cache the compiled kernels" in err2
        assert out2.split("TOTAL")[1] == out.split("TOTAL")[1]  # the same flight
    finally:
        _restore(package)


# a planner cost (baselines.planning.cost_kernels.path_costs, which inlines the env's
# terrain_height from another file) of one straight path through a fixed peak
CROSS_FILE = """
import numpy as np
import pytest
import uav_timewindow_env as U
from baselines.planning.problem import PathProblem
terrain = U.Terrain(0.0, np.array([[50.0, 50.0, 40.0, 15.0, 15.0]]))
scenario = U.Scenario(lower=np.zeros(3), upper=np.full(3, 100.0), terrain=terrain,
                      starts=np.array([[5.0, 5.0, 10.0]]), goals=np.array([[95.0, 95.0, 10.0]]),
                      windows=np.array([[40.0, 60.0]]), start_headings=np.zeros(1),
                      start_speeds=np.full(1, 2.0))
problem = PathProblem(scenario)
cost = problem.evaluate(0, problem.straight_line(0)[None], 2.0)
print("FROM", U.__file__)
print("TERRAIN", repr(float(cost.terrain[0])))
"""


def test_editing_a_callee_recompiles_its_callers_in_other_files(tmp_path):
    """Numba alone keys a cached kernel on its own file: after an edit to
    ``terrain_height`` (kernels.py) it would load the old compiled ``path_costs``
    (cost_kernels.py) and give the old cost. The kernel cache's stamp covers every kernel
    module, so the edit recompiles the caller."""
    site = tmp_path / "site"
    for package in ("uav_timewindow_env", "baselines"):
        source = Path(U.__file__).parent.parent / package
        shutil.copytree(source, site / package, ignore=shutil.ignore_patterns("__pycache__"))
    cache = tmp_path / "numba_cache"

    def terrain_term() -> float:
        res = subprocess.run([sys.executable, "-c", CROSS_FILE], capture_output=True,
                             text=True, timeout=600, cwd=site,
                             env={**os.environ, "PYTHONPATH": str(site),
                                  "NUMBA_CACHE_DIR": str(cache)})
        assert res.returncode == 0, res.stderr
        assert f"FROM {site / 'uav_timewindow_env' / '__init__.py'}" in res.stdout
        return float(res.stdout.split("TERRAIN", 1)[1])

    before = terrain_term()
    assert before > 0.0  # the path runs through the peak: the edit below must show
    kernels_py = site / "uav_timewindow_env" / "kernels.py"
    source = kernels_py.read_text()
    marker = ("        total += math.exp(-(nx * nx + ny * ny)) * peaks[j, 2]\n"
              "    return base + total\n")
    assert source.count(marker) == 1  # terrain_height's last line
    kernels_py.write_text(source.replace(marker, marker.replace("base + total",
                                                                "base + total + 2.0")))
    after = terrain_term()
    # the ground 2 m higher under every sample: each sample short of H_min is 2 m shorter
    assert after > before, (before, after)
    assert after == terrain_term()  # and the recompiled caller is cached in its turn


def test_a_kernel_outside_a_kernel_module_is_refused():
    from uav_timewindow_env.kernel_cache import kernel, kernel_sources

    def double(x):
        return 2.0 * x

    with pytest.raises(ValueError, match="is not a kernel module"):
        kernel(double)
    names = {p.name for p in kernel_sources()}
    assert {"kernel_cache.py", "kernels.py", "cost_kernels.py"} <= names
