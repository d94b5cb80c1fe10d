"""uav-tw train: artefacts, resume, bad input; PPOAgent save/load round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.cli import main
from agents.ppo import PPOAgent, TrainConfig
from agents.reference import run_episode
from uav_timewindow_env import parallel_env

TINY = ["--total-steps", "1024", "--n-scenarios", "2", "--n-steps", "64", "--batch-size",
        "256", "--n-epochs", "1", "--eval-every", "512", "--eval-episodes", "1",
        "--checkpoint-every", "512", "--no-progress"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo") / "run"
    assert main(["train", *TINY, "--out", str(out)]) == 0
    return out


def test_train_writes_every_artefact(trained):
    for name in ("config.json", "model.zip", "vecnormalize.pkl", "best/model.zip",
                 "best/vecnormalize.pkl", "checkpoints/ppo_512_steps.zip",
                 "checkpoints/ppo_vecnormalize_512_steps.pkl"):
        assert (trained / name).is_file(), name
    assert any((trained / "tb").rglob("events.out.tfevents.*"))
    cfg = json.loads((trained / "config.json").read_text())
    assert cfg["total_steps"] == 1024 and cfg["n_scenarios"] == 2


def test_train_reports_the_held_out_evaluation(trained):
    from agents.evaluate import held_out_scenarios
    from agents.ppo import evaluate_policy_episodes

    report = json.loads((trained / "held_out.json").read_text())
    assert report["episodes"] == 1 and report["eval_seed"] == TrainConfig.eval_seed
    for name in ("final", "best"):
        r = report[name]
        assert set(r) == {"on_time_rate", "in_window_share", "centre_error", "success_rate",
                          "arrival_spread", "flight_time_error"}
        assert 0.0 <= r["on_time_rate"] <= 1.0 and 0.0 <= r["in_window_share"] <= 1.0
    # the report is what flying the saved policy on those scenarios gives
    again = evaluate_policy_episodes(PPOAgent.load(trained), "paper",
                                     held_out_scenarios("paper", TrainConfig.eval_seed, [0]))
    for key, value in again.items():  # NaN (nobody arrived) equals NaN here
        stored = report["final"][key]
        assert value == stored or (np.isnan(value) and np.isnan(stored)), key


def test_train_prints_the_held_out_figures(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", *[a if a != "1024" else "512" for a in TINY], "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "held-out evaluation (1 episodes, seed 1000003):" in text
    assert "final  on-time success" in text and "UAVs inside their window" in text


def test_resume_continues_from_the_last_checkpoint(trained, tmp_path):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(trained, run)
    (run / "model.zip").unlink()
    assert main(["train", *[a if a != "1024" else "2048" for a in TINY], "--out", str(run),
                 "--resume"]) == 0
    steps = sorted(int(p.stem.split("_")[1]) for p in (run / "checkpoints").glob("ppo_*.zip"))
    assert steps[-1] == 2048 and 1024 in steps
    from stable_baselines3 import PPO

    assert PPO.load(run / "model.zip").num_timesteps == 2048


def test_ppo_agent_round_trip_gives_identical_actions(trained):
    a = PPOAgent.load(trained)
    b = PPOAgent.load(trained)
    obs = np.random.default_rng(0).uniform(-1, 1, (7, 30)).astype(np.float32)
    np.testing.assert_array_equal(a.act_array(obs), b.act_array(obs))
    assert np.all(np.abs(a.act_array(obs)) <= 1.0)
    # it flies a whole episode of the paper preset
    env = parallel_env(config="paper")
    infos = run_episode(env, a, seed=3)
    assert set(infos) == set(env.possible_agents)
    assert all(i["status"] != "flying" for i in infos.values())


def test_bad_train_input(trained, tmp_path, capsys):
    assert main(["train", *TINY, "--out", str(trained)]) == 2  # would overwrite a run
    assert "already holds a training run" in capsys.readouterr().err
    assert main(["train", *TINY, "--out", str(tmp_path / "empty"), "--resume"]) == 2
    assert "nothing to resume" in capsys.readouterr().err
    assert main(["train", *TINY, "--gamma", "1.5", "--out", str(tmp_path / "g")]) == 2
    assert "gamma must be in (0, 1]" in capsys.readouterr().err
    assert not (tmp_path / "g").exists()
    with pytest.raises(ValueError, match="n_scenarios must be >= 1"):
        TrainConfig(n_scenarios=0)
    with pytest.raises(FileNotFoundError, match=r"model\.zip not found"):
        PPOAgent.load(tmp_path)


def test_incompatible_model_is_refused(trained):
    agent = PPOAgent.load(trained)
    env = parallel_env(config="paper", graph="complete")  # 3 neighbours: 46 entries
    env.reset(seed=0)
    with pytest.raises(ValueError, match="trained on observations of size 30"):
        agent.reset(env)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [("n_steps", 2.5, "n_steps must be an integer"), ("seed", True, "seed must be an integer"),
     ("net_arch", (), "net_arch must be positive"), ("preset", "x", "preset must be one of"),
     ("learning_rate", 0.0, "learning_rate must be > 0")],
)
def test_train_config_validation(field, value, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(**{field: value})


def test_train_flags_of_the_other_engine_are_refused(tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["train", "--engine", "sb3", "--num-env-runners", "2", "--out", str(out)]) == 2
    assert "--num-env-runners: not a setting of --engine sb3" in capsys.readouterr().err
    assert main(["train", "--engine", "rllib", "--n-scenarios", "2", "--eval-every", "5",
                 "--out", str(out)]) == 2
    assert "--eval-every, --n-scenarios: not a setting of --engine rllib" in (
        capsys.readouterr().err)
    assert main(["train", "--ray-address", "auto", "--out", str(out)]) == 2
    assert "--ray-address: not a setting of --engine sb3" in capsys.readouterr().err
    assert not out.exists()


def test_shared_train_flags_mean_the_same_for_both_engines():
    """A flag both engines take has one default: the two configs agree on it."""
    import dataclasses

    from agents.rllib_ppo import RLlibTrainConfig

    sb3 = {f.name: f.default for f in dataclasses.fields(TrainConfig)}
    rllib = {f.name: f.default for f in dataclasses.fields(RLlibTrainConfig)}
    shared = set(sb3) & set(rllib)
    assert {"preset", "total_steps", "batch_size", "n_epochs", "learning_rate", "gamma",
            "seed", "net_arch", "checkpoint_every"} <= shared
    assert {k: sb3[k] for k in shared} == {k: rllib[k] for k in shared}


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [("num_env_runners", -1, "num_env_runners must be >= 0"),
     ("train_batch_size", 0, "train_batch_size must be >= 1"),
     ("gamma", 0.0, r"gamma must be in \(0, 1\]"), ("seed", 1.5, "seed must be an integer"),
     ("preset", "x", "preset must be one of")],
)
def test_rllib_train_config_validation(field, value, message):
    from agents.rllib_ppo import RLlibTrainConfig

    with pytest.raises(ValueError, match=message):
        RLlibTrainConfig(**{field: value})


def test_linear_schedule_anneals_to_zero_and_constant_stays():
    from agents.ppo import LinearSchedule

    cfg = TrainConfig(learning_rate=3e-4, lr_schedule="linear")
    sched = cfg.learning_rate_schedule()
    assert isinstance(sched, LinearSchedule)
    assert sched(1.0) == 3e-4 and sched(0.5) == 1.5e-4 and sched(0.0) == 0.0
    assert TrainConfig().learning_rate_schedule() == 3e-4  # the default
    with pytest.raises(ValueError, match="lr_schedule must be one of"):
        TrainConfig(lr_schedule="cosine")


def test_reward_overrides_reach_the_env_weights():
    w = TrainConfig(reward="window=1, window_estimate=speed", gamma=0.97).reward_weights()
    assert w.window == 1.0 and w.window_estimate == "speed" and w.shaping_gamma == 0.97
    assert TrainConfig().reward_weights().shaping_gamma == 0.99
    for bad, message in [("window", "is not name=value"), ("nope=1", "is not name=value"),
                         ("shaping_gamma=0.5", "shaping_gamma is always gamma"),
                         ("window=x", "window must be a number"),
                         ("window=-1", "reward: reward weight window must be finite"),
                         ("window_target=edge", "window_target must be one of")]:
        with pytest.raises(ValueError, match=message):
            TrainConfig(reward=bad)


def test_train_refuses_a_bad_reward_flag_at_the_cli(tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["train", "--reward", "window=-1", "--out", str(out)]) == 2
    assert "reward weight window must be finite and >= 0" in capsys.readouterr().err
    assert not out.exists()
