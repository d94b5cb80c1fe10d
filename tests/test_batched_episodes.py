"""Flying a policy on many held-out scenarios at once (fly_policy_episodes) gives the
records that flying each in the PettingZoo env (fly_episode) gives, to the bit, for a
policy whose rows do not depend on the batch they are computed in."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.acting.base import PolicyAgent
from agents.acting.episodes import fly_episode, fly_policy_episodes, held_out_scenarios
from uav_timewindow_env import BatchedEnv, observation_size


class LinearPolicy(PolicyAgent):
    """A fixed linear policy, computed row by row in float64 (no batch effects)."""

    def __init__(self, n_neighbours: int, seed: int) -> None:
        self.obs_size = observation_size(n_neighbours)
        self.w = np.random.default_rng(seed).normal(0.0, 0.4, (self.obs_size, 3))

    def act_array(self, obs):
        self.check_size(obs.shape[-1])
        return np.tanh(np.einsum("no,oa->na", obs.astype(np.float64), self.w)).astype(np.float32)


def without_compute(record):
    return json.dumps({k: v for k, v in record.items() if k != "compute_time"})


@pytest.mark.parametrize("preset", ["paper", "random"])
def test_batched_records_equal_the_pettingzoo_ones(preset):
    scenarios = held_out_scenarios(preset, 11, range(12))
    agent = LinearPolicy(BatchedEnv(scenarios[:1]).core.n_neighbours, seed=3)
    one = [fly_episode(agent, preset, s, trajectory=True) for s in scenarios]
    many = fly_policy_episodes(agent, scenarios, trajectory=True)
    assert [without_compute(r) for r in many] == [without_compute(r) for r in one]
    # the episodes are not all alike: the test sees arrivals and failures
    statuses = {s for r in one for s in r["statuses"]}
    assert len(statuses) >= 2


def test_a_policy_of_another_observation_size_is_refused():
    scenarios = held_out_scenarios("paper", 11, range(2))
    agent = LinearPolicy(BatchedEnv(scenarios[:1]).core.n_neighbours + 1, seed=1)
    with pytest.raises(ValueError, match="observations of size"):
        fly_policy_episodes(agent, scenarios)
