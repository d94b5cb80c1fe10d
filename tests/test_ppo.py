"""uav-tw train: artefacts, checkpoints and resume (after a kill, from scratch, a truncated
checkpoint, extending a finished run, best/ kept), bad input; PPOAgent loading (round
trip, and refusing folders that would need unpickling)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from optional_deps import require

require("stable_baselines3", "rl")

from agents.acting.ppo_agent import PPOAgent  # noqa: E402
from agents.acting.reference import run_episode  # noqa: E402
from agents.cli import main  # noqa: E402
from agents.training.ppo import TrainConfig  # noqa: E402
from uav_timewindow_env import parallel_env  # noqa: E402
from uav_timewindow_env.infos import status_name  # noqa: E402

TINY = ["--total-steps", "1024", "--n-scenarios", "2", "--n-steps", "64", "--batch-size",
        "256", "--n-epochs", "1", "--eval-every", "512", "--eval-episodes", "1",
        "--checkpoint-every", "512", "--no-progress"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo") / "run"
    assert main(["train", *TINY, "--out", str(out)]) == 0
    return out


def test_train_writes_every_artefact(trained):
    for name in ("config.json", "model.zip", "policy.json", "vecnormalize.npz",
                 "best/model.zip", "best/policy.json", "best/vecnormalize.npz",
                 "best/score.json", "checkpoints/step_512.pt", "checkpoints/step_1024.pt"):
        assert (trained / name).is_file(), name
    assert not list(trained.rglob("*.pkl")) and not list(trained.rglob("*.tmp"))
    assert any((trained / "tb").rglob("events.out.tfevents.*"))
    cfg = json.loads((trained / "config.json").read_text())
    assert cfg["total_steps"] == 1024 and cfg["n_scenarios"] == 2


def test_train_reports_the_held_out_evaluation(trained):
    from agents.acting.episodes import held_out_scenarios
    from agents.training.ppo import evaluate_policy_episodes

    report = json.loads((trained / "held_out.json").read_text())
    assert report["episodes"] == 1 and report["eval_seed"] == TrainConfig.eval_seed
    for name in ("final", "best"):
        r = report[name]
        assert set(r) == {"on_time_rate", "in_window_share", "centre_error", "success_rate",
                          "arrival_spread", "flight_time_error"}
        assert 0.0 <= r["on_time_rate"] <= 1.0 and 0.0 <= r["in_window_share"] <= 1.0
    # the report is what flying the saved policy on those scenarios gives
    again = evaluate_policy_episodes(PPOAgent.load(trained),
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


def _final(folder):
    """num_timesteps, n_updates and the weights of the policy in ``folder``."""
    from agents.acting.policy_folder import load_model

    model = load_model(folder)
    return model.num_timesteps, model._n_updates, model.policy.state_dict()


def _same_run(a, b):
    import torch

    (steps_a, updates_a, w_a), (steps_b, updates_b, w_b) = _final(a), _final(b)
    assert (steps_a, updates_a) == (steps_b, updates_b)
    assert w_a.keys() == w_b.keys()
    for k in w_a:  # bit for bit: same machine, same thread count
        assert torch.equal(w_a[k], w_b[k]), k


def test_a_killed_run_resumes_to_where_an_uninterrupted_one_ends(trained, tmp_path,
                                                                  monkeypatch, capsys):
    """Killed right after its first checkpoint (512 steps, between the first update and
    the second rollout), the run resumes to the same 1024 steps, 2 updates and weights
    as the uninterrupted ``trained``."""
    from agents.training import ppo_checkpoint

    write = ppo_checkpoint.write_checkpoint

    def write_then_die(folder, state):
        write(folder, state)
        raise KeyboardInterrupt("killed")

    monkeypatch.setattr(ppo_checkpoint, "write_checkpoint", write_then_die)
    run = tmp_path / "run"
    assert main(["train", *TINY, "--out", str(run)]) == 130  # as Ctrl-C would end it
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("uav-tw train: interrupted by Ctrl-C; the checkpoints in ")
    assert last.endswith(f"resume with: uav-tw train {' '.join(TINY)} --out {run} --resume")
    monkeypatch.undo()
    assert [p.name for p in (run / "checkpoints").iterdir()] == ["step_512.pt"]
    assert main(["train", *TINY, "--out", str(run)]) == 2  # a new run would overwrite it
    assert "use --resume or another --out (--resume continues" in capsys.readouterr().err
    assert main(["train", *TINY, "--out", str(run), "--resume"]) == 0
    text = capsys.readouterr().out
    assert "resuming" in text and "(512 steps, 1 updates)" in text
    assert _final(trained)[:2] == (1024, 2)
    _same_run(run, trained)


def test_a_run_killed_before_its_first_checkpoint_restarts_with_resume(trained, tmp_path,
                                                                       capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text((trained / "config.json").read_text())  # all it left
    assert main(["train", *TINY, "--out", str(run), "--resume"]) == 0
    assert "training" in capsys.readouterr().out  # "... from scratch"
    _same_run(run, trained)


def test_a_truncated_newest_checkpoint_falls_back_to_the_one_before(trained, tmp_path,
                                                                    capsys):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(trained, run)
    newest = run / "checkpoints" / "step_1024.pt"
    newest.write_bytes(newest.read_bytes()[:5000])  # what a kill inside a save would leave
    assert main(["train", *TINY, "--out", str(run), "--resume"]) == 0
    text = capsys.readouterr().out
    assert f"checkpoint {newest} is unreadable" in text and "falling back" in text
    assert "resuming" in text and "from step_512.pt" in text
    _same_run(run, trained)


def test_a_finished_run_is_extended_by_a_larger_total(trained, tmp_path, capsys):
    """1024 steps, then --resume --total-steps 2048: the same as 2048 from the start."""
    import shutil

    longer = [a if a != "1024" else "2048" for a in TINY]
    straight = tmp_path / "straight"
    assert main(["train", *longer, "--out", str(straight)]) == 0
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    assert main(["train", *TINY, "--out", str(run), "--resume"]) == 0  # nothing left to do
    assert "already trained to 1,024 steps" in capsys.readouterr().out
    assert main(["train", *longer, "--out", str(run), "--resume"]) == 0
    assert _final(straight)[:2] == (2048, 4)
    _same_run(run, straight)
    assert json.loads((run / "config.json").read_text())["total_steps"] == 2048
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == [
        "step_1536.pt", "step_2048.pt"]  # the newest two


def test_resume_refuses_what_changes_the_learning_problem(trained, tmp_path, capsys):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(trained, run)
    assert main(["train", *TINY, "--gamma", "0.9", "--seed", "4", "--out", str(run),
                 "--resume"]) == 2
    err = capsys.readouterr().err
    assert "'gamma': (0.99, 0.9)" in err and "'seed': (0, 4)" in err
    assert "only total_steps, n_steps" in err
    shrink = [a if a != "1024" else "512" for a in TINY]
    assert main(["train", *shrink, "--out", str(run), "--resume"]) == 2
    assert "total_steps may only grow, stored 1024, given 512" in capsys.readouterr().err
    (run / "checkpoints" / "ppo_512_steps.zip").write_bytes(b"")  # an older version's
    assert main(["train", *TINY, "--out", str(run), "--resume"]) == 2
    assert "written in the older pickled format" in capsys.readouterr().err


def test_best_keeps_its_score_across_a_resume(trained, tmp_path):
    """best/ from before a resume is replaced only by a better evaluation."""
    import shutil

    import torch

    from agents.training import ppo_checkpoint

    run = tmp_path / "run"
    shutil.copytree(trained, run)
    state = torch.load(run / "checkpoints" / "step_1024.pt", weights_only=True)
    kept = json.loads((run / "best" / "score.json").read_text())
    assert json.loads(state["trainer"])["best"] == {k: kept[k] for k in ("score", "steps")}
    # a best/ that no evaluation of this run can beat (on-time success 200%)
    kept["score"] = [2.0, 2.0, 0.0]
    (run / "best" / "score.json").write_text(json.dumps(kept))
    before = (run / "best" / "model.zip").read_bytes()
    longer = [a if a != "1024" else "2048" for a in TINY]
    assert main(["train", *longer, "--out", str(run), "--resume"]) == 0
    assert (run / "best" / "model.zip").read_bytes() == before
    newest = ppo_checkpoint.checkpoint_files(run / "checkpoints")[-1][1]
    best = json.loads(torch.load(newest, weights_only=True)["trainer"])["best"]
    assert best["score"] == [2.0, 2.0, 0.0]


def test_ppo_agent_round_trip_gives_identical_actions(trained):
    a = PPOAgent.load(trained)
    b = PPOAgent.load(trained)
    obs = np.random.default_rng(0).uniform(-1, 1, (7, 30)).astype(np.float32)
    np.testing.assert_array_equal(a.act_array(obs), b.act_array(obs))
    assert np.all(np.abs(a.act_array(obs)) <= 1.0)
    # it flies a whole episode of the paper preset
    env = parallel_env(preset="paper")
    infos = run_episode(env, a, seed=3)
    assert set(infos) == set(env.possible_agents)
    assert all(status_name(i) != "flying" for i in infos.values())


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
    env = parallel_env(preset="paper", graph="complete")  # 3 neighbours: 46 entries
    env.reset(seed=0)
    with pytest.raises(ValueError, match="trained on observations of size 30"):
        agent.reset(env)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [("n_steps", 2.5, "n_steps must be an integer"), ("seed", True, "seed must be an integer"),
     ("net_arch", (), "net_arch must be positive"), ("preset", "x", "preset must be a task of"),
     ("learning_rate", 0.0, "learning_rate must be > 0"),
     ("checkpoint_minutes", 0.0, "checkpoint_minutes must be a finite number > 0"),
     ("checkpoint_minutes", float("inf"), "checkpoint_minutes must be a finite number > 0")],
)
def test_train_config_validation(field, value, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(**{field: value})


def test_train_flags_of_the_other_engine_are_refused(tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["train", "--engine", "sb3", "--num-env-runners", "2", "--out", str(out)]) == 2
    assert "--num-env-runners: not a setting of --engine sb3" in capsys.readouterr().err
    assert main(["train", "--num-envs-per-env-runner", "4", "--out", str(out)]) == 2
    assert "--num-envs-per-env-runner: not a setting of --engine sb3" in (
        capsys.readouterr().err)
    assert main(["train", "--engine", "rllib", "--n-scenarios", "2", "--eval-every", "5",
                 "--out", str(out)]) == 2
    assert "--eval-every, --n-scenarios: not a setting of --engine rllib" in (
        capsys.readouterr().err)
    assert main(["train", "--ray-address", "auto", "--out", str(out)]) == 2
    assert "--ray-address: not a setting of --engine sb3" in capsys.readouterr().err
    assert not out.exists()


def test_shared_train_flags_take_each_engines_default():
    """A flag both engines take is one flag; where the engines' defaults differ, the help
    names both and each engine's config gets its own default unless the flag is given."""
    import argparse
    import dataclasses

    from agents.cli.train import add_train_flags, check
    from agents.training.rllib_ppo import RLlibTrainConfig

    sb3 = {f.name: f.default for f in dataclasses.fields(TrainConfig)}
    rllib = {f.name: f.default for f in dataclasses.fields(RLlibTrainConfig)}
    shared = set(sb3) & set(rllib)
    assert {"preset", "total_steps", "batch_size", "n_epochs", "learning_rate", "gamma",
            "seed", "net_arch", "checkpoint_every"} <= shared
    differ = sorted(k for k in shared if sb3[k] != rllib[k])
    assert differ, "the engines share every default: this test no longer tests anything"
    parser = argparse.ArgumentParser()
    parser.add_argument("--engine", default="sb3")
    parser.add_argument("--ray-address", default=None)
    add_train_flags(parser)
    helps = {a.dest: a.help for a in parser._actions}
    for name in differ:
        assert f"default: sb3 {sb3[name]}, rllib {rllib[name]}" in helps[name].replace(
            "(", "").replace(")", ""), helps[name]
    for engine, cls, defaults in (("sb3", TrainConfig, sb3),
                                  ("rllib", RLlibTrainConfig, rllib)):
        config = check(parser.parse_args(["--engine", engine]))
        assert isinstance(config, cls)
        assert {k: getattr(config, k) for k in differ} == {k: defaults[k] for k in differ}
        name = differ[0]
        # a value each engine takes (RLlib's log_std_init sets its free log std)
        value, extra = {"log_std_init": ("-1.0", {"rllib": ["--free-log-std"]})}.get(
            name, ("7", {}))
        given = check(parser.parse_args(["--engine", engine, "--" + name.replace("_", "-"),
                                         value, *extra.get(engine, [])]))
        assert getattr(given, name) == float(value)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [("num_env_runners", -1, "num_env_runners must be >= 0"),
     ("num_envs_per_env_runner", 0, "num_envs_per_env_runner must be >= 1"),
     ("train_batch_size", 0, "train_batch_size must be >= 1"),
     ("gamma", 0.0, r"gamma must be in \(0, 1\]"), ("seed", 1.5, "seed must be an integer"),
     ("preset", "x", "preset must be one of")],
)
def test_rllib_train_config_validation(field, value, message):
    from agents.training.rllib_ppo import RLlibTrainConfig

    with pytest.raises(ValueError, match=message):
        RLlibTrainConfig(**{field: value})


def test_linear_schedule_anneals_to_zero_and_constant_stays():
    from agents.acting.policy_folder import LinearSchedule

    cfg = TrainConfig(learning_rate=3e-4, lr_schedule="linear")
    sched = cfg.learning_rate_schedule()
    assert isinstance(sched, LinearSchedule)
    assert sched(1.0) == 3e-4 and sched(0.5) == 1.5e-4 and sched(0.0) == 0.0
    assert TrainConfig().learning_rate_schedule() == TrainConfig.learning_rate  # constant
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


def test_log_std_init_reaches_sb3(tmp_path):
    import torch

    from agents.training.ppo import _build_model

    for value in (0.0, -0.5):
        config = TrainConfig(n_scenarios=2, n_steps=8, batch_size=16, log_std_init=value)
        _, _, model = _build_model(config, tmp_path)
        assert torch.equal(model.policy.log_std.detach(), torch.full((3,), value))
    for bad in (float("nan"), float("inf"), 3.0, True, "x"):
        with pytest.raises(ValueError, match="log_std_init must be a number in"):
            TrainConfig(log_std_init=bad)


def test_training_curves_read_the_held_out_evaluations_from_tb(trained, tmp_path, capsys):
    from agents.measuring.training_curves import Curve, first_reaching, main, read_curve

    curve = read_curve(trained)
    assert curve.steps == [512, 1024]  # TINY evaluates every 512 steps
    assert all(0.0 <= v <= 1.0 for v in curve.values)
    assert curve.seconds == sorted(curve.seconds) and curve.seconds[0] >= 0.0
    hand = Curve(trained, [10, 20, 30], [1.0, 2.0, 3.0], [0.5, 0.9, 0.95])
    assert first_reaching(hand, 0.9) == (20, 2.0)
    assert first_reaching(hand, 0.96) is None
    out = tmp_path / "curves.png"
    assert main(["--out", str(out), f"tiny={trained}", f"tiny={trained}"]) == 0
    assert out.stat().st_size > 10_000
    assert "tiny (" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["--out", str(out), "no-label"])
    with pytest.raises(SystemExit):
        main(["--out", str(out), f"x={tmp_path}"])  # no tb/ there
    assert "no TensorBoard event file" in capsys.readouterr().err
