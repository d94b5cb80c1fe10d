"""The kernels as plain Python (``NUMBA_DISABLE_JIT=1``) and the on-disk cache of their
compiled code, each in fresh processes."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

# a few steps of the PettingZoo env with seeded random actions; saves what it saw
EPISODE = """
import sys
import numpy as np
import uav_timewindow_env as U
env = U.parallel_env(config="paper")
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
    assert first["step_world"] == [0, 1]  # compiled, then written to the cache
    assert any(p.endswith(".nbi") for _, _, files in os.walk(cache) for p in files)
    second = stats()
    assert sum(miss for _, miss in second.values()) == 0, second  # nothing compiled
    for name in ("step_world", "observe", "reward_parts", "estimated_arrival",
                 "terrain_heights"):
        assert second[name] == [1, 0], (name, second)
