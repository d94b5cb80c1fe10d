"""A batched step observes only the UAVs that flew in it: those that had ended before it
get zeros (the idle observation, what the SB3 adapter feeds its idle slots), those that
end in it their last observation, and the idle UAVs still enter their neighbours'
observations as before."""

from __future__ import annotations

import numpy as np
import pytest

from uav_timewindow_env import BatchedEnv, make_config
from uav_timewindow_env.core import FLYING
from uav_timewindow_env.observations import estimated_arrival, observe


@pytest.mark.parametrize("threads", [None, 2])
def test_ended_uavs_get_the_idle_observation_and_the_rest_is_unchanged(threads):
    cfg = make_config("random", n_uavs=4)
    rng = np.random.default_rng(7)
    n = 300 if threads else 3  # the parallel kernels run from PARALLEL_MIN_BATCH slots
    env = BatchedEnv([cfg.sample(rng) for _ in range(n)], threads=threads)
    seen_idle = seen_ending = 0
    for _ in range(60):
        flying_before = env.core.flying
        out = env.step(rng.uniform(-1, 1, (n, 4, 3)))
        full = observe(env.core, estimated_arrival(env.core))  # every UAV observed
        idle = ~flying_before
        assert not out.obs[idle].any()
        np.testing.assert_array_equal(out.obs[~idle], full[~idle])
        ending = flying_before & out.terminated
        assert out.obs[ending].any(axis=-1).all()  # the terminal observation is there
        seen_idle += int(idle.sum())
        seen_ending += int(ending.sum())
        done = ~env.core.flying.any(axis=1)
        if done.any():
            env.reset(np.flatnonzero(done), [cfg.sample(rng) for _ in range(done.sum())],
                      return_obs=False)
    assert seen_idle > 0 and seen_ending > 0  # both cases met


def test_observe_marks_only_what_it_is_told():
    cfg = make_config("paper")
    env = BatchedEnv([cfg.sample(np.random.default_rng(0))])
    eta = estimated_arrival(env.core)
    full = observe(env.core, eta)
    idle = np.array([[False, True, False, True]])
    some = observe(env.core, eta, ~idle)  # observed: all but the idle ones
    assert not some[idle].any()
    np.testing.assert_array_equal(some[~idle], full[~idle])
    assert (env.core.status == FLYING).all() and full.any(axis=-1).all()
