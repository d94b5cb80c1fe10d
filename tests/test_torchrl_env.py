"""The TorchRL env on the batched core (:mod:`agents.training.torchrl_env`): its specs,
the per-UAV ends on a hand-made episode, auto-reset and seeding.

Marked ``marl``: they need torchrl, which CI installs in ``.venv-marl`` (``.ci/run``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from optional_deps import require

pytestmark = pytest.mark.marl

import uav_timewindow_env as U  # noqa: E402

FULL, SLOW = [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]


def _env_class():
    require("torchrl", "marl")
    from agents.training.torchrl_env import UAVTorchRLEnv

    return UAVTorchRLEnv


@pytest.mark.parametrize("preset", ["paper", "random"])
def test_check_env_specs(preset):
    from_class = _env_class()
    from torchrl.envs.utils import check_env_specs

    env = from_class(3, preset=preset, seed=0)
    assert env.batch_size == (3,)
    assert env.group_map == {"uavs": [f"uav_{i}" for i in range(env.n_uavs)]}
    assert env.full_action_spec["uavs", "action"].shape == (3, env.n_uavs, 3)
    assert set(env.full_done_spec.keys(True, True)) == {
        "done", "terminated", "truncated", ("uavs", "done"), ("uavs", "terminated"),
        ("uavs", "truncated")}
    check_env_specs(env, seed=0)


def _hand_made(make_scenario):
    """4 UAVs, flat ground but one peak: ``uav_0`` starts 6 from its slot and arrives on
    step 2 at full speed, ``uav_1`` flies into the peak on step 3, ``uav_2`` and ``uav_3``
    fly away from their slots and are truncated at ``max_steps = 5``."""
    terrain = U.Terrain(base_height=0.0, peaks=np.array([[30.0, 50.0, 40.0, 3.0, 3.0]]))
    return make_scenario(
        [[10.0, 10.0, 20.0], [20.0, 50.0, 10.0], [50.0, 80.0, 50.0], [50.0, 20.0, 50.0]],
        [[16.0, 10.0, 20.0], [90.0, 50.0, 10.0], [90.0, 80.0, 50.0], [90.0, 20.0, 50.0]],
        headings=[0.0, 0.0, math.pi, math.pi], terrain=terrain, max_steps=5)


def test_per_uav_ends_on_a_hand_made_episode(make_scenario):
    """One UAV arrives early, one crashes, the rest truncate: each ends on its own step
    with its own flag (termination and truncation apart), then appears zero and done
    (observation 0, reward 0, ``done = terminated = True``, ``truncated = False``); the
    root ``done`` comes with the last UAV, ``truncated`` since two timed out; the
    scenario is then redrawn. A flying UAV's observation and reward are the PettingZoo
    env's."""
    import torch

    scenario = _hand_made(make_scenario)
    env = _env_class()(1, preset=U.make_config("random", n_uavs=4), seed=0,
                       scenarios=[scenario])
    ours = U.parallel_env(preset="random", n_uavs=4)
    ours.reset(options={"scenario": scenario})
    agents = ours.possible_agents
    acts = np.array([FULL, FULL, SLOW, SLOW], dtype=np.float32)
    td = env.reset()
    assert not td["uavs", "done"].any() and not td["done"].any()
    # per step: terminated and truncated of each UAV, by hand
    want_term = [[0, 0, 0, 0], [1, 0, 0, 0], [1, 1, 0, 0], [1, 1, 0, 0], [1, 1, 0, 0]]
    want_trunc = [[0, 0, 0, 0]] * 4 + [[0, 0, 1, 1]]
    ended: set[str] = set()
    statuses: dict[str, str] = {}
    for t in range(5):
        td["uavs", "action"] = torch.from_numpy(acts[None])
        full, td = env.step_and_maybe_reset(td)
        nxt = full["next"]
        obs, rew, term, trunc, infos = ours.step({a: acts[agents.index(a)]
                                                  for a in ours.agents})
        for a, info in infos.items():
            statuses[a] = U.status_name(info)
        got_term = nxt["uavs", "terminated"][0, :, 0].tolist()
        got_trunc = nxt["uavs", "truncated"][0, :, 0].tolist()
        assert got_term == [bool(x) for x in want_term[t]], t
        assert got_trunc == [bool(x) for x in want_trunc[t]], t
        assert nxt["uavs", "done"][0, :, 0].tolist() == [
            bool(a or b) for a, b in zip(want_term[t], want_trunc[t], strict=True)]
        for i, a in enumerate(agents):
            o = nxt["uavs", "observation"][0, i].numpy()
            r = nxt["uavs", "reward"][0, i, 0].item()
            if a in ended:  # ended on an earlier step: zero and done
                assert not o.any() and r == 0.0
            else:
                np.testing.assert_array_equal(o, obs[a])
                assert r == np.float32(rew[a])
                assert (term[a], trunc[a]) == (bool(want_term[t][i]), bool(want_trunc[t][i]))
        ended |= {a for i, a in enumerate(agents) if want_term[t][i] or want_trunc[t][i]}
        last = t == 4
        assert nxt["done"].item() is last and nxt["truncated"].item() is last
        assert not nxt["terminated"].item()
    assert [statuses[a] for a in agents] == ["arrived", "crashed", "timeout", "timeout"]
    assert not ours.agents
    # auto-reset: a new scenario, every UAV flying with a real observation
    assert not td["uavs", "done"].any() and not td["done"].any()
    assert (np.abs(td["uavs", "observation"][0].numpy()).sum(axis=1) > 0).all()
    assert env.batch.core.scenarios[0] is not scenario


def _rollout(env, steps: int, seed: int):
    import torch

    rng = np.random.default_rng(seed)
    td = env.reset()
    out = []
    for _ in range(steps):
        a = rng.uniform(-1, 1, (env.n_scenarios, env.n_uavs, 3)).astype(np.float32)
        td["uavs", "action"] = torch.from_numpy(a)
        full, td = env.step_and_maybe_reset(td)
        out += [full["next"].clone(), td.clone()]  # the step, and what the next one starts on
    return out


def test_seeding_and_auto_reset_are_deterministic():
    """The same seed, the same scenarios (the first ``B`` draws of ``default_rng(seed)``)
    and, with the same actions, the same rollout through several auto-resets, bit for
    bit; ``set_seed`` does what the constructor's seed does."""
    cls = _env_class()
    a, b, c = cls(3, seed=7), cls(3, seed=7), cls(3, seed=99)
    c.set_seed(7)
    rng = np.random.default_rng(7)
    first = [U.make_config("paper").sample(rng) for _ in range(3)]
    ra, rb, rc = (_rollout(e, 160, 1) for e in (a, b, c))
    assert sum(int(td["done"].sum()) for td in ra) >= 3  # scenarios did end and reset
    for x, y, z in zip(ra, rb, rc, strict=True):
        assert (x == y).all() and (x == z).all()
    d = cls(3, seed=7)
    d.reset()
    for got, want in zip(d.batch.core.scenarios, first, strict=True):
        np.testing.assert_array_equal(got.terrain.peaks, want.terrain.peaks)


def test_without_redraw_an_ended_scenario_restarts():
    cls = _env_class()
    env = cls(2, seed=3, redraw=False)
    env.reset()
    before = list(env.batch.core.scenarios)
    out = _rollout(env, 120, 2)
    assert sum(int(td["done"].sum()) for td in out) >= 2
    assert all(a is b for a, b in zip(env.batch.core.scenarios, before, strict=True))


def test_the_fast_partial_reset_gives_the_generic_one():
    """:meth:`UAVTorchRLEnv.maybe_reset` writing the reset rows itself, and TorchRL's
    generic partial reset (``fast_reset = False``): the same rollout, every entry, bit for
    bit, through many scenario ends."""
    cls = _env_class()

    class Generic(cls):
        fast_reset = False

    fast, generic = cls(6, seed=4), Generic(6, seed=4)
    ra, rb = _rollout(fast, 120, 5), _rollout(generic, 120, 5)
    assert sum(int(td["done"].sum()) for td in ra) >= 6
    for x, y in zip(ra, rb, strict=True):
        assert set(x.keys(True, True)) == set(y.keys(True, True))
        assert (x == y).all()


def test_bad_arguments_are_one_line_errors(make_scenario):
    cls = _env_class()
    with pytest.raises(ValueError, match="n_scenarios must be an integer >= 1, got 0"):
        cls(0)
    with pytest.raises(ValueError, match=r"scenarios: expected 2 \(n_scenarios\), got 1"):
        cls(2, scenarios=[make_scenario([[10.0, 10.0, 20.0]], [[20.0, 10.0, 20.0]])])
    one = make_scenario([[10.0, 10.0, 20.0]], [[20.0, 10.0, 20.0]])
    with pytest.raises(ValueError, match="each must have the 4 UAVs of preset 'paper'"):
        cls(1, scenarios=[one])
