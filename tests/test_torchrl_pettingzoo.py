"""TorchRL's own PettingZoo route: ``PettingZooWrapper(env=parallel_env(...))``.

The wrapper builds one tensor spec per info key from the reset infos, so the env's infos
are flat dicts of numbers (:mod:`uav_timewindow_env.infos`). Here: it passes TorchRL's
``check_env_specs`` and flies the same episodes as the env itself on the same seeds and
actions, masked (``use_mask=True, done_on_any=False``: the whole episode, ended UAVs
masked) and as a researcher's first try leaves it (the wrapper's episode ends when the
first UAV does).

Marked ``marl``: they need torchrl, which CI installs in ``.venv-marl`` (``.ci/run``).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from optional_deps import require

pytestmark = pytest.mark.marl

from uav_timewindow_env import INFO_KEYS, parallel_env  # noqa: E402


def _wrapper(preset: str = "paper", **kwargs):
    require("torchrl", "marl")
    from torchrl.envs import PettingZooWrapper

    with warnings.catch_warnings():  # its note that it was tested on another PettingZoo
        warnings.simplefilter("ignore")
        return PettingZooWrapper(env=parallel_env(preset=preset), **kwargs)


@pytest.mark.parametrize("kwargs", [{}, {"use_mask": True, "done_on_any": False}])
def test_the_wrapper_passes_check_env_specs(kwargs):
    env = _wrapper(**kwargs)
    from torchrl.envs.utils import check_env_specs

    assert env.group_map == {"uav": [f"uav_{i}" for i in range(4)]}
    assert set(env.observation_spec["uav", "info"].keys()) == set(INFO_KEYS)
    check_env_specs(env, seed=0)


def _ours(preset: str, seed: int, actions: list[np.ndarray]):
    """Our env's episode on ``seed`` with ``actions[t]`` ``(U, 3)`` (rows of ended UAVs
    given too, as the wrapper gives them): per step ``(obs, rewards, terms, truncs,
    infos)``."""
    env = parallel_env(preset=preset)
    env.reset(seed=seed)
    steps = []
    for a in actions:
        if not env.agents:
            break
        steps.append(env.step({u: a[i] for i, u in enumerate(env.possible_agents)}))
    return env.possible_agents, steps


def _theirs(env, seed: int, actions: list[np.ndarray]):
    import torch

    td = env.reset(seed=seed)
    out = []
    for a in actions:
        td["uav", "action"] = torch.as_tensor(a, dtype=torch.float32)
        td = env.step(td)["next"]
        out.append(td)
        if bool(td["done"]):
            break
    return out


@pytest.mark.parametrize(("preset", "seed"), [("paper", 3), ("random", 11)])
def test_the_masked_wrapper_flies_our_episodes(preset, seed):
    """Every step of the whole episode: a flying UAV's observation, reward, ends and infos
    as ours (as float32); ``mask`` says it flies on after the step; a UAV that ended
    before has the zero observation, reward 0 and ``terminated = truncated = True`` (the
    wrapper's mark of an agent gone from the dicts)."""
    env = _wrapper(preset, use_mask=True, done_on_any=False)
    rng = np.random.default_rng(seed)
    actions = [rng.uniform(-1, 1, (4, 3)).astype(np.float32) * 0.4 for _ in range(400)]
    agents, ours = _ours(preset, seed, actions)
    theirs = _theirs(env, seed, actions)
    assert len(theirs) == len(ours)
    assert bool(theirs[-1]["done"]) and not any(bool(td["done"]) for td in theirs[:-1])
    ended_before: set[str] = set()
    for (obs, rew, term, trunc, infos), td in zip(ours, theirs, strict=True):
        mask = td["uav", "mask"].numpy()
        for i, a in enumerate(agents):
            if a in ended_before:
                assert not mask[i]
                assert not td["uav", "observation"][i].any()
                assert td["uav", "reward"][i, 0].item() == 0.0
                assert td["uav", "terminated"][i, 0] and td["uav", "truncated"][i, 0]
                continue
            assert mask[i] == (not (term[a] or trunc[a]))
            np.testing.assert_array_equal(td["uav", "observation"][i].numpy(), obs[a])
            assert td["uav", "reward"][i, 0].item() == np.float32(rew[a])
            assert td["uav", "terminated"][i, 0].item() == term[a]
            assert td["uav", "truncated"][i, 0].item() == trunc[a]
            for key in INFO_KEYS:
                assert td["uav", "info", key][i].item() == np.float32(infos[a][key]), key
            if term[a] or trunc[a]:
                ended_before.add(a)
    assert ended_before == set(agents)


def test_the_default_wrapper_ends_its_episode_with_the_first_uav():
    """``PettingZooWrapper(env=parallel_env())`` as it comes: our episode up to the step
    the first UAV ends, on which the wrapper's episode is done."""
    env = _wrapper()
    seed = 5
    rng = np.random.default_rng(seed)
    actions = [rng.uniform(-1, 1, (4, 3)).astype(np.float32) * 0.4 for _ in range(400)]
    agents, ours = _ours("paper", seed, actions)
    theirs = _theirs(env, seed, actions)
    first_end = next(t for t, (_, _, term, trunc, _) in enumerate(ours)
                     if any(term.values()) or any(trunc.values()))
    assert len(theirs) == first_end + 1
    for (obs, rew, term, trunc, _), td in zip(ours, theirs, strict=False):
        got = td["uav", "observation"].numpy()
        np.testing.assert_array_equal(got, np.stack([obs[a] for a in agents]))
        np.testing.assert_array_equal(td["uav", "reward"][:, 0].numpy(),
                                      np.float32([rew[a] for a in agents]))
        np.testing.assert_array_equal(td["uav", "terminated"][:, 0].numpy(),
                                      [term[a] for a in agents])
        np.testing.assert_array_equal(td["uav", "truncated"][:, 0].numpy(),
                                      [trunc[a] for a in agents])
