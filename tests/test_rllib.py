"""RLlib: the env wrapper's episode end, ``uav-tw train --engine rllib`` and ``RLlibAgent``.

Marked ``rllib``: they need ``ray[rllib]``, which pins ``gymnasium==1.2.2``, so CI runs them
in a second venv (``.venv-rllib``, see ``.ci/run``).
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from optional_deps import require

try:
    import ray.rllib  # noqa: F401
    import torch
except ImportError:
    HAVE_RLLIB = False
else:
    HAVE_RLLIB = True

# deselected with -m "not rllib" (the first CI venv); where selected, ray[rllib] and torch
# must import under CI=true, and are skipped with their names elsewhere (_needs_rllib)
pytestmark = pytest.mark.rllib

from agents.cli import main  # noqa: E402
from uav_timewindow_env import parallel_env  # noqa: E402


@pytest.fixture(autouse=True)
def _needs_rllib() -> None:
    """Checked when a test runs, not at import: the first CI venv, built without
    ray[rllib], collects this file and deselects its tests."""
    require("ray.rllib", "rllib")
    require("torch", "rllib")


if HAVE_RLLIB:
    from agents.training.rllib_env import RLlibUAVEnv, episode_end
    from agents.training.rllib_obs_filter import SharedMeanStdFilter
    from agents.training.rllib_ppo import (
        RLlibAgent,
        RLlibTrainConfig,
        filter_dir,
        load_filter_state,
        train_rllib,
    )

TINY = ["--engine", "rllib", "--total-steps", "600", "--train-batch-size", "200",
        "--batch-size", "128", "--n-epochs", "1", "--net-arch", "16,16",
        "--checkpoint-every", "300", "--num-envs-per-env-runner", "2", "--no-progress"]


def _pushes(checkpoint) -> int:
    """Observations the saved observation filter has seen."""
    return int(load_filter_state(checkpoint)["shared"]["running_stats"][0]["num_pushes"])


def test_episode_end_rule():
    assert episode_end(2, {"uav_0": True}) == (False, False)
    assert episode_end(0, {"uav_0": False, "uav_1": False}) == (True, False)
    assert episode_end(0, {"uav_0": False, "uav_1": True}) == (False, True)
    assert episode_end(0, {"uav_0": True, "__all__": False}) == (False, True)
    assert episode_end(0, {"__all__": True}) == (True, False)


def _dive(env, seed):
    """uav_0 dives at full speed into the ground or out of the box, the others fly level
    and slowly; returns (steps, terminateds, truncateds) of uav_0's last step."""
    obs, _ = env.reset(seed=seed)
    steps = 0
    while True:
        actions = {a: np.array([0, -1, 1] if a == "uav_0" else [0, 0, -1], np.float32)
                   for a in obs}
        obs, _, terminateds, truncateds, _ = env.step(actions)
        steps += 1
        if terminateds.get("uav_0") or truncateds.get("uav_0"):
            return steps, terminateds, truncateds


@pytest.mark.parametrize("seed", [0, 3])
def test_mixed_last_step_ends_the_episode(seed):
    """uav_0 ends (terminated) in the very step the others hit max_steps (truncated): the
    step's own flags are mixed, so Ray's rule (all of that step's terminateds, all of its
    truncateds) would say neither; ours ends the episode as truncated, and a loop that
    follows the MultiAgentEnv contract (step until ``__all__``) stops right there."""
    k, _, _ = _dive(parallel_env(preset="paper"), seed)
    env = RLlibUAVEnv({"preset": "paper", "max_steps": k})
    steps, terminateds, truncateds = _dive(env, seed)
    assert steps == k and not env.par_env.agents
    own_t = {a: v for a, v in terminateds.items() if a != "__all__"}
    own_tr = {a: v for a, v in truncateds.items() if a != "__all__"}
    assert own_t["uav_0"] and not own_tr["uav_0"]
    assert not all(own_t.values()) and not all(own_tr.values())  # the edge
    assert truncateds["__all__"] is True and terminateds["__all__"] is False
    with pytest.raises(RuntimeError):
        env.step({})  # the empty step RLlib would have made is refused by our env


def test_episode_goes_on_while_agents_fly():
    env = RLlibUAVEnv({"preset": "paper"})
    obs, _ = env.reset(seed=1)
    actions = {a: np.zeros(3, np.float32) for a in obs}
    _, _, terminateds, truncateds, _ = env.step(actions)
    assert env.par_env.agents
    assert terminateds["__all__"] is False and truncateds["__all__"] is False


def test_rllib_samples_short_episodes_with_mixed_ends(local_ray):
    """RLlib's own sampler and learner over episodes cut at 5 steps (mixed last steps
    are common there) complete a training iteration."""
    config = RLlibTrainConfig(route="pettingzoo", train_batch_size=800, batch_size=100,
                              n_epochs=1, net_arch=(8,), num_envs_per_env_runner=8
                              ).algorithm_config()
    config.environment(env_config={"preset": "paper", "max_steps": 5})
    algo = config.build_algo()
    try:
        result = algo.train()
    finally:
        algo.stop()
    assert result["env_runners"]["num_episodes"] >= 10


def test_a_run_stopped_before_its_first_checkpoint_resumes_from_scratch(tmp_path, local_ray,
                                                                        capsys):
    """As the SB3 trainer: ``--resume`` on a folder with a config and no checkpoint yet
    (stopped in its first iterations) trains from the beginning, logging each iteration
    once."""
    out = tmp_path / "rl"
    assert main(["train", *TINY, "--out", str(out)]) == 0
    for part in ("checkpoints", "checkpoint"):  # what a stop before the first leaves
        shutil.rmtree(out / part)
    capsys.readouterr()
    assert main(["train", *TINY, "--out", str(out), "--resume"]) == 0
    assert f"no checkpoint in {out / 'checkpoints'} yet: training {out} from scratch" in (
        capsys.readouterr().err)
    rows = (out / "progress.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == list(range(1, len(rows) + 1))
    assert int(rows[-1].split(",")[1]) >= 600 and (out / "checkpoint").is_dir()


def test_train_writes_checkpoint_resume_and_evaluate_loads_it(tmp_path, local_ray, capsys):
    out = tmp_path / "rl"
    assert main(["train", *TINY, "--out", str(out)]) == 0
    stored = json.loads((out / "config.json").read_text())
    assert stored["engine"] == "rllib" and stored["total_steps"] == 600
    assert (out / "checkpoint" / "rllib_checkpoint.json").is_file()
    rows = (out / "progress.csv").read_text().splitlines()
    assert rows[0].startswith("iteration,agent_steps") and len(rows) >= 2
    done = int(rows[-1].split(",")[1])
    assert done >= 600
    assert list((out / "checkpoints").glob("steps_*"))

    # a second run into the same folder is refused, --resume continues
    assert main(["train", *TINY, "--out", str(out)]) == 2
    assert "already holds" in capsys.readouterr().err
    # a kill after the last checkpoint loses the iterations since: drop the newest
    # checkpoint, so --resume restarts from an older one and must not log them twice
    ckpts = sorted((out / "checkpoints").glob("steps_*"), key=lambda p: int(p.name[6:]))
    assert len(ckpts) >= 2
    shutil.rmtree(ckpts[-1])
    restored = json.loads((ckpts[-2] / "progress.json").read_text())
    more = [x if x != "600" else str(done + 200) for x in TINY]
    assert main(["train", *more, "--out", str(out), "--resume"]) == 0
    rows2 = (out / "progress.csv").read_text().splitlines()
    iters = [int(r.split(",")[0]) for r in rows2[1:]]
    assert iters == list(range(1, len(iters) + 1))
    assert len(iters) > restored["iterations"]
    assert rows2[1:restored["iterations"] + 1] == rows[1:restored["iterations"] + 1]
    assert int(rows2[-1].split(",")[1]) >= done + 200
    # the observation filter was restored with the checkpoint, not started afresh: it
    # has seen the restored checkpoint's observations plus one per agent-step since
    new_steps = int(rows2[-1].split(",")[1]) - restored["agent_steps"]
    assert _pushes(out / "checkpoint") >= _pushes(ckpts[-2]) + new_steps
    assert _pushes(ckpts[-2]) >= restored["agent_steps"] > 0

    agent = RLlibAgent.load(out)
    env = parallel_env(preset="paper")
    obs, _ = env.reset(seed=0)
    agent.reset(env)
    a1, a2 = agent.act(obs), agent.act(obs)
    for name in obs:
        assert a1[name].shape == (3,) and a1[name].dtype == np.float32
        assert np.all(np.abs(a1[name]) <= 1) and np.array_equal(a1[name], a2[name])

    ev = tmp_path / "ev"
    assert main(["evaluate", "--agents", f"straight,rllib={out}", "--episodes", "2",
                 "--workers", "1", "--out", str(ev), "--no-figures"]) == 0
    table = (ev / "comparison.md").read_text()
    assert f"rllib={out}" in table or "rllib" in table
    records = [json.loads(x) for x in (ev / "episodes.jsonl").read_text().splitlines()[1:]]
    assert sorted({r["agent"] for r in records}) == sorted(["straight", f"rllib={out}"])
    # the rllib row carries the headline: on-time success with its interval
    row = next(ln for ln in table.splitlines() if ln.startswith(f"| rllib={out} |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "2" and cells[2].endswith("%") and "-" in cells[3]
    for r in records:
        if r["agent"] == f"rllib={out}":
            assert len(r["arrival_times"]) == len(r["windows"]) == 4
            assert isinstance(r["on_time"], bool)


def test_resume_refuses_other_config_and_empty_folder(tmp_path, local_ray):
    """(A folder with a config but no checkpoint trains from scratch: the test above.)"""
    with pytest.raises(FileNotFoundError, match="nothing to resume"):
        train_rllib(RLlibTrainConfig(), tmp_path / "empty", resume=True)
    out = tmp_path / "rl"
    out.mkdir()
    (out / "config.json").write_text(json.dumps({"engine": "rllib",
                                                 **RLlibTrainConfig().to_json()}))
    with pytest.raises(ValueError, match="differs"):
        train_rllib(RLlibTrainConfig(seed=5), out, resume=True)
    sb3 = tmp_path / "sb3"
    sb3.mkdir()
    (sb3 / "config.json").write_text(json.dumps(RLlibTrainConfig().to_json()))  # no engine
    with pytest.raises(ValueError, match="not trained with --engine rllib"):
        train_rllib(RLlibTrainConfig(), sb3, resume=True)


def test_agent_flies_the_module_behind_the_saved_observation_filter(tmp_path, local_ray):
    """One training iteration: RLlibAgent loads the filter state RLlib saved (the one the
    restored algorithm's env runner holds, with every observation of the iteration in
    it), applies it frozen, and its actions are the module's deterministic actions on
    those normalised observations."""
    from ray.rllib.algorithms.algorithm import Algorithm

    out = tmp_path / "rl"
    assert main(["train", *TINY, "--total-steps", "1", "--route", "pettingzoo",
                 "--train-batch-size", "800", "--out", str(out)]) == 0
    steps = json.loads((out / "checkpoint" / "progress.json").read_text())["agent_steps"]
    assert _pushes(out / "checkpoint") >= steps > 0
    agent = RLlibAgent.load(out)
    assert agent.obs_filter is not None
    env = parallel_env(preset="paper")
    obs_dict, _ = env.reset(seed=7)
    obs = np.stack([obs_dict[a] for a in env.agents])
    for _ in range(3):
        obs = np.concatenate([obs, obs + np.float32(0.1)])
    normalised = agent.normalise(obs)
    assert normalised.dtype == np.float32 and not np.allclose(normalised, obs, atol=0.05)

    algo = Algorithm.from_checkpoint(str((out / "checkpoint").resolve()))
    try:
        (piece,) = [c for c in algo.env_runner._env_to_module.connectors
                    if isinstance(c, SharedMeanStdFilter)]
        running = piece._filters["shared"]
        assert running.running_stats.n == agent.obs_filter.running_stats.n
        assert np.array_equal(running(obs, update=False), normalised)
        module = algo.get_module("shared")
        with torch.no_grad():
            logits = module.forward_inference(
                {"obs": torch.as_tensor(normalised)})["action_dist_inputs"]
        expected = module.get_inference_action_dist_cls().from_logits(
            logits).to_deterministic().sample().numpy()
    finally:
        algo.stop()
    actions = agent.act_array(obs)
    assert np.array_equal(actions, np.clip(expected, -1, 1).astype(np.float32))
    unfiltered = RLlibAgent(agent.module).act_array(obs)  # the filter changes the actions
    assert not np.allclose(unfiltered, actions)

    # a policy saved without a filter flies unnormalised; so does a checkpoint of an
    # older version (no data files, no filter), loaded through RLlib with trust_pickle
    (out / "checkpoint" / "rllib_obs_filter.npz").unlink()
    assert RLlibAgent.load(out).obs_filter is None
    for name in ("rllib_policy.json", "rllib_policy.pt"):
        (out / "checkpoint" / name).unlink()
    shutil.rmtree(filter_dir(out / "checkpoint"))
    assert RLlibAgent.load(out, trust_pickle=True).obs_filter is None


def test_resume_refuses_a_run_from_before_the_routes(tmp_path):
    out = tmp_path / "rl"
    out.mkdir()
    stored = RLlibTrainConfig().to_json()
    del stored["route"]
    (out / "config.json").write_text(json.dumps({"engine": "rllib", **stored}))
    with pytest.raises(ValueError, match="before --route"):
        train_rllib(RLlibTrainConfig(), out, resume=True)


def test_resume_refuses_a_checkpoint_without_observation_filter(tmp_path):
    out = tmp_path / "rl"
    old = out / "checkpoints" / "steps_10"
    old.mkdir(parents=True)
    (old / "rllib_checkpoint.json").write_text("{}")
    (old / "progress.json").write_text('{"agent_steps": 10, "env_steps": 3, "iterations": 1}')
    (out / "config.json").write_text(json.dumps({"engine": "rllib",
                                                 **RLlibTrainConfig().to_json()}))
    with pytest.raises(ValueError, match="no observation filter"):
        train_rllib(RLlibTrainConfig(), out, resume=True)


def test_agent_refuses_wrong_observation_size(tmp_path, local_ray):
    out = tmp_path / "rl"
    assert main(["train", *TINY, "--total-steps", "1", "--out", str(out)]) == 0
    agent = RLlibAgent.load(out)
    with pytest.raises(ValueError, match="observations of size"):
        agent.reset(parallel_env(preset="paper", graph="complete"))
    with pytest.raises(FileNotFoundError, match="no RLlib checkpoint"):
        RLlibAgent.load(tmp_path)


def test_bench_rl_rllib_prints_both_engines(capsys):
    assert main(["bench", "rl", "--engine", "rllib", "--steps", "300", "--n-envs", "2",
                 "--n-steps", "16", "--batch-size", "32", "--n-epochs", "2", "--rounds", "2",
                 "--env-runners", "0", "--envs-per-runner", "1,2"]) == 0
    text = capsys.readouterr().out
    assert "SB3 through our UAVVecEnv adapter (2 scenarios)" in text
    for route in ("batched", "pettingzoo"):
        assert f"RLlib {route}, 0 env runner(s) x 1 scenario(s)" in text
        assert f"RLlib {route}, 0 env runner(s) x 2 scenario(s)" in text
