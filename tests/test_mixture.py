"""The generalist: ``uav-tw train --task mixture`` (or ``paper,swarm8``) trains one policy
on tasks of different swarm sizes; observations padded with unused neighbour slots to one
size, in training and when the policy flies a smaller task."""

from __future__ import annotations

import json

import numpy as np
import pytest
from optional_deps import require

require("stable_baselines3", "rl")

from agents.acting.ppo_agent import PPOAgent  # noqa: E402
from agents.cli import main  # noqa: E402
from agents.training.mixture import (  # noqa: E402
    mixture_observation_size,
    mixture_tasks,
    scenarios_per_task,
)
from agents.training.ppo import TrainConfig  # noqa: E402
from agents.training.rllib_ppo import RLlibTrainConfig  # noqa: E402
from agents.training.sb3_vec_env import MixtureVecEnv, UAVVecEnv  # noqa: E402
from uav_timewindow_env import TASKS  # noqa: E402
from uav_timewindow_env.observations import NEIGHBOUR_FEATURES  # noqa: E402

TINY = ["--total-steps", "1024", "--n-scenarios", "4", "--n-steps", "16", "--batch-size",
        "256", "--n-epochs", "1", "--eval-every", "512", "--eval-episodes", "1",
        "--checkpoint-every", "512", "--no-progress"]


def test_mixture_names_every_task_or_a_list_and_refuses_bad_ones():
    assert mixture_tasks("paper") is None
    assert mixture_tasks("mixture") == tuple(TASKS)
    assert mixture_tasks("paper, swarm8") == ("paper", "swarm8")
    for bad, message in [("paper,bogus", "unknown: 'bogus'"), ("paper,paper", "two or more"),
                         ("bogus", "unknown: 'bogus'")]:
        with pytest.raises(ValueError, match=message):
            mixture_tasks(bad)


def test_the_padded_size_is_the_largest_and_each_task_gets_about_equal_slots():
    assert mixture_observation_size(tuple(TASKS)) == 62
    assert mixture_observation_size(("paper", "swarm8")) == 54
    counts = scenarios_per_task(tuple(TASKS), 64)  # the numbers agents.training.mixture gives
    assert counts == {"paper": 8, "random": 8, "staggered": 5, "swarm8": 4, "swarm16": 2,
                      "swarm32": 1, "dense": 8, "dem": 5}
    assert sum(n * TASKS[t].config.n_uavs for t, n in counts.items()) == 252


def test_train_configs_take_a_mixture_only_where_it_trains():
    assert TrainConfig(preset="mixture").tasks == tuple(TASKS)
    assert TrainConfig(preset="paper,dem").is_mixture
    assert not TrainConfig(preset="dem").is_mixture
    with pytest.raises(ValueError, match="unknown: 'nope'"):
        TrainConfig(preset="paper,nope")
    with pytest.raises(ValueError, match="a mixture of tasks trains with --engine sb3"):
        RLlibTrainConfig(preset="mixture")


def test_mixture_slots_are_each_tasks_padded_with_zeros():
    env = MixtureVecEnv(("paper", "swarm8"), n_scenarios=4, seed=3)
    alone = UAVVecEnv(2, preset="paper", seed=MixtureVecEnv._task_seed(3, 0))
    assert env.num_envs == 2 * 4 + 1 * 8 and env.observation_space.shape == (54,)
    obs = env.reset()
    first = alone.reset()
    assert obs.shape == (16, 54)
    np.testing.assert_array_equal(obs[:8, :30], first)  # the paper slots, as the task's own
    assert not obs[:8, 30:].any()  # padded: unused nearest slots (status flag 0)
    assert obs[8:, 30:].any()  # swarm8 senses 3 nearest
    rng = np.random.default_rng(0)
    for _ in range(40):
        a = rng.uniform(-1, 1, (16, 3))
        obs, rewards, dones, infos = env.step(a)
        o2, r2, d2, _ = alone.step(a[:8])
        np.testing.assert_array_equal(obs[:8, :30], o2)
        np.testing.assert_array_equal(rewards[:8], r2)
        np.testing.assert_array_equal(dones[:8], d2)
        assert {i["task"] for i in infos} == {"paper", "swarm8"}
        for i in infos:
            if "terminal_observation" in i:
                assert i["terminal_observation"].shape == (54,)


def test_mixture_state_continues_bit_for_bit_and_the_same_seed_repeats():
    def run(env, steps, seed=0):
        rng = np.random.default_rng(seed)
        return [env.step(rng.uniform(-1, 1, (env.num_envs, 3)))[0] for _ in range(steps)]

    a = MixtureVecEnv(("paper", "swarm8"), n_scenarios=4, seed=5)
    a.reset()
    run(a, 10)
    state = a.get_state()
    after = run(a, 30, seed=1)
    b = MixtureVecEnv(("paper", "swarm8"), n_scenarios=4, seed=99)
    b.reset()
    b.set_state(state)
    for x, y in zip(after, run(b, 30, seed=1), strict=True):
        np.testing.assert_array_equal(x, y)
    c = MixtureVecEnv(("paper", "dense"), n_scenarios=4, seed=5)
    with pytest.raises(ValueError, match="not this mixture's"):
        c.set_state(state)


def test_a_generalist_trains_resumes_and_flies_each_task_padded(tmp_path, capsys):
    out = tmp_path / "mix"
    assert main(["train", "--task", "paper,swarm8", *TINY, "--out", str(out)]) == 0
    meta = json.loads((out / "policy.json").read_text())
    assert meta["pads_neighbour_slots"] is True and meta["observation_space"]["shape"] == [54]
    assert json.loads((out / "best" / "policy.json").read_text())["pads_neighbour_slots"]
    report = json.loads((out / "held_out.json").read_text())
    assert report["tasks"] == ["paper", "swarm8"]
    assert main(["train", "--task", "paper,swarm8", *TINY[:-1], "--total-steps", "1536",
                 "--no-progress", "--out", str(out), "--resume"]) == 0
    assert "resuming" in capsys.readouterr().out

    agent = PPOAgent.load(out)
    obs = np.random.default_rng(0).uniform(-1, 1, (3, 30)).astype(np.float32)
    padded = np.concatenate([obs, np.zeros((3, 24), np.float32)], axis=1)
    np.testing.assert_array_equal(agent.act_array(obs), agent.act_array(padded))
    with pytest.raises(ValueError, match="trained on observations of size 54, the env gives"
                                         " 62"):
        agent.check_size(62)
    with pytest.raises(ValueError, match="size 54, the env gives 29"):
        agent.check_size(29)  # not whole neighbour slots
    agent.pads_neighbour_slots = False  # a per-task policy pads nothing
    with pytest.raises(ValueError, match="size 54, the env gives 30"):
        agent.check_size(30)
    assert (54 - 30) % NEIGHBOUR_FEATURES == 0

    ev = tmp_path / "ev"
    assert main(["evaluate", "--task", "paper", "--agents", f"ppo={out}", "--episodes", "2",
                 "--workers", "1", "--no-figures", "--out", str(ev)]) == 0
    records = [json.loads(line) for line in (ev / "episodes.jsonl").read_text().splitlines()[1:]]
    assert len(records) == 2 and all(len(r["statuses"]) == 4 for r in records)

    from agents.measuring.leaderboard import LeaderboardConfig, run_leaderboard

    board = LeaderboardConfig(tasks=("paper", "swarm8"), episodes="1", planners=(), ppo="",
                              generalist=str(out))
    rows = run_leaderboard(board, tmp_path / "lb", progress=False)
    assert [(r["task"], r["name"], r["episodes"]) for r in rows] == [
        ("paper", "straight", 1), ("paper", "generalist", 1), ("swarm8", "straight", 1),
        ("swarm8", "generalist", 1)]
    stored = json.loads((tmp_path / "lb" / "swarm8" / "generalist" / "config.json").read_text())
    assert stored["agents"] == [f"ppo={out}"] and stored["seed"] == TASKS["swarm8"].held_out_seed


def test_train_refuses_a_bad_mixture_in_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["train", "--task", "paper,swarm99", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert "argument --task/--preset:" in err and "unknown: 'swarm99'" in err
    assert len(err.strip().splitlines()) == 1
