"""BenchMARL on our env: the task, ``uav-tw train --engine benchmarl`` (runs, checkpoints,
resumes), the policy folder ``uav-tw evaluate --agents benchmarl=DIR`` flies, and doctored
folders refused with one line.

Marked ``marl``: they need benchmarl and torchrl, which CI installs in ``.venv-marl``
(``.ci/run``).
"""

from __future__ import annotations

import json
import pickle
import shutil

import numpy as np
import pytest
from optional_deps import require
from pickle_payload import Marker

pytestmark = pytest.mark.marl

from agents.cli import main  # noqa: E402

TINY = ["--total-steps", "2048", "--num-envs", "8", "--train-batch-size", "1024",
        "--batch-size", "256", "--n-epochs", "1", "--checkpoint-every", "1024",
        "--net-arch", "16,16"]


def _train(out, *extra):
    require("benchmarl", "marl")
    return main(["train", "--engine", "benchmarl", *TINY, "--out", str(out), *extra])


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("benchmarl") / "mappo"
    assert _train(out, "--algorithm", "mappo") == 0
    return out


def _frames(out):
    return sorted(int(p.stem.split("_")[1])
                  for p in out.glob("benchmarl/*/checkpoints/checkpoint_*.pt"))


def test_a_short_experiment_runs_checkpoints_and_resumes(trained, tmp_path):
    """2048 agent-steps of 4 UAVs: 512 frames, two iterations of 256, a checkpoint after
    each; ``--resume`` with twice the steps continues from the last one to 1024 frames in
    the same BenchMARL folder; the policy folder is rewritten."""
    out = tmp_path / "run"
    shutil.copytree(trained, out)
    assert _frames(out) == [256, 512]
    stored = json.loads((out / "config.json").read_text())
    assert stored["engine"] == "benchmarl" and stored["algorithm"] == "mappo"
    before = (out / "policy" / "benchmarl_policy.pt").read_bytes()
    args = [a if a != "2048" else "4096" for a in TINY]
    assert main(["train", "--engine", "benchmarl", *args, "--out", str(out), "--resume"]) == 0
    assert _frames(out)[-1] == 1024 and len(list(out.glob("benchmarl/*"))) == 1
    assert (out / "policy" / "benchmarl_policy.pt").read_bytes() != before
    # a new run into a folder that holds one, and a resume that changes the problem
    assert _train(out) == 2
    assert main(["train", "--engine", "benchmarl", *TINY, "--algorithm", "ippo", "--out",
                 str(out), "--resume"]) == 2


@pytest.mark.parametrize("algorithm", ["ippo", "masac"])
def test_ippo_and_masac_train_and_write_their_policy(tmp_path, algorithm):
    out = tmp_path / algorithm
    assert _train(out, "--algorithm", algorithm) == 0
    spec = json.loads((out / "policy" / "benchmarl_policy.json").read_text())
    assert spec["algorithm"] == algorithm and spec["hidden"] == [16, 16]


def test_the_agent_acts_as_benchmarl_policy(tmp_path):
    """The policy folder's network and BenchMARL's own deterministic policy give the same
    actions on the same raw observations: BenchMARL's policy on the observations its
    env's normaliser hands it, the agent on the raw ones through the frozen statistics
    the folder holds (those the training ended with)."""
    require("benchmarl", "marl")
    import torch
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from agents.acting.benchmarl_folder import BenchMARLAgent
    from agents.training.benchmarl_train import (
        BenchMARLTrainConfig,
        _write_policy,
        build_experiment,
        env_transform,
    )
    from agents.training.torchrl_env import UAVTorchRLEnv
    from agents.training.torchrl_obs_norm import ObservationMeanStd

    config = BenchMARLTrainConfig(total_steps=1024, num_envs=8, train_batch_size=1024,
                                  batch_size=256, n_epochs=1, net_arch=(16, 16))
    (tmp_path / "b").mkdir()
    experiment = build_experiment(config, tmp_path / "b")
    norm = env_transform(experiment, ObservationMeanStd)
    experiment.run()
    _write_policy(experiment, config, tmp_path / "policy", norm)
    stored = json.loads((tmp_path / "policy" / "benchmarl_policy.json").read_text())[
        "observation_normalization"]
    assert stored["count"] > 100 and stored["mean"] == norm.mean.tolist()
    td = UAVTorchRLEnv(5, seed=3).reset()
    raw = td["uavs", "observation"].clone()
    norm.frozen = True
    td["uavs", "observation"] = norm.normalised(raw)
    assert not torch.equal(td["uavs", "observation"], raw)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        want = experiment.policy(td)["uavs", "action"].numpy()
    got = BenchMARLAgent.load(tmp_path).act_array(raw.numpy().reshape(-1, raw.shape[-1]))
    np.testing.assert_allclose(got, want.reshape(-1, 3), rtol=0, atol=1e-5)


def _evaluate(folder, tmp_path, capsys):
    capsys.readouterr()
    rc = main(["evaluate", "--agents", f"straight,benchmarl={folder}", "--episodes", "2",
               "--no-figures", "--workers", "1", "--out", str(tmp_path / "eval")])
    return rc, capsys.readouterr().err


def test_evaluate_flies_the_trained_policy_on_the_held_out_scenarios(trained, tmp_path,
                                                                      capsys):
    rc, _ = _evaluate(trained, tmp_path, capsys)
    assert rc == 0
    records = [r for r in (json.loads(line) for line in
               (tmp_path / "eval" / "episodes.jsonl").read_text().splitlines())
               if "episode" in r]  # the first line is the sweep's identity
    assert sorted((r["episode"], r["agent"]) for r in records) == [
        (k, a) for k in range(2) for a in sorted(["straight", f"benchmarl={trained}"])]
    by = {(r["episode"], r["agent"]): r for r in records}
    for k in range(2):  # the same held-out scenario for both agents
        assert by[(k, "straight")]["windows"] == by[(k, f"benchmarl={trained}")]["windows"]


def _copy(trained, tmp_path):
    folder = tmp_path / "copy"
    shutil.copytree(trained, folder)
    return folder


def test_benchmarl_pickles_are_never_read(trained, tmp_path, capsys):
    """BenchMARL's own pickled files (config.pkl, its checkpoints) replaced by payloads:
    the agent and evaluate read only the policy's data files."""
    folder = _copy(trained, tmp_path)
    marker = tmp_path / "ran"
    for p in [*folder.rglob("*.pkl"), *folder.rglob("checkpoint_*.pt")]:
        p.write_bytes(pickle.dumps(Marker(marker)))
    rc, _ = _evaluate(folder, tmp_path, capsys)
    assert rc == 0 and not marker.exists()


def test_weights_that_are_a_pickle_payload_are_refused(trained, tmp_path, capsys):
    import torch

    from agents.acting.benchmarl_folder import WEIGHTS_FILE, BenchMARLAgent
    from agents.acting.policy_folder import UnsafePolicyError

    folder = _copy(trained, tmp_path)
    marker = tmp_path / "ran"
    torch.save({"0.weight": Marker(marker)}, folder / "policy" / WEIGHTS_FILE)
    with pytest.raises(UnsafePolicyError, match=rf"{WEIGHTS_FILE}: not plain tensors"):
        BenchMARLAgent.load(folder)
    rc, err = _evaluate(folder, tmp_path, capsys)
    assert rc == 2 and WEIGHTS_FILE in err and len(err.strip().splitlines()) == 1
    assert not marker.exists()


@pytest.mark.parametrize(("name", "damage"), [
    ("benchmarl_policy.pt", "truncate"), ("benchmarl_policy.pt", "garbage"),
    ("benchmarl_policy.json", "truncate"), ("benchmarl_policy.json", "garbage"),
    ("benchmarl_policy.json", "hidden"), ("benchmarl_policy.json", "format"),
    ("benchmarl_policy.json", "negative variance"), ("benchmarl_policy.json", "short mean"),
])
def test_a_doctored_folder_is_refused_with_one_line(trained, tmp_path, capsys, name, damage):
    folder = _copy(trained, tmp_path)
    path = folder / "policy" / name
    data = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        path.write_bytes(np.random.default_rng(1).bytes(len(data)))
    else:
        spec = json.loads(data)
        if damage == "hidden":
            spec["hidden"] = [16, 17]  # a network the weights do not fit
            path = folder / "policy" / "benchmarl_policy.pt"
        elif damage == "negative variance":
            spec["observation_normalization"]["var"][3] = -1.0
        elif damage == "short mean":
            spec["observation_normalization"]["mean"].pop()
        else:
            spec["format"] = "uav-tw-benchmarl-policy/0"
        (folder / "policy" / name).write_text(json.dumps(spec))
    rc, err = _evaluate(folder, tmp_path, capsys)
    assert rc == 2 and str(path) in err and len(err.strip().splitlines()) == 1, err


def test_a_folder_without_a_policy_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:  # argparse's refusal of --agents
        _evaluate(tmp_path, tmp_path, capsys)
    assert info.value.code == 2 and "no BenchMARL policy" in capsys.readouterr().err


@pytest.mark.parametrize(("field", "value", "message"), [
    ("reward_scaling", "auto", "reward_scaling must be one of"),
    ("normalize_advantage", 1, "normalize_advantage must be true or false"),
    ("grad_clip", -0.5, "grad_clip must be a finite number >= 0"),
    ("grad_clip", float("inf"), "grad_clip must be a finite number >= 0"),
    ("mappo_critic", "shared", "mappo_critic must be one of"),
])
def test_bad_settings_are_refused_by_name(field, value, message):
    from agents.training.benchmarl_train import BenchMARLTrainConfig

    with pytest.raises(ValueError, match=message) as info:
        BenchMARLTrainConfig(**{field: value})
    assert repr(value) in str(info.value)


def test_the_task_takes_the_reward_scalings_of_the_config():
    require("benchmarl", "marl")
    from agents.training.benchmarl_task import TASK_REWARD_SCALINGS, UAVTask
    from agents.training.benchmarl_train import REWARD_SCALINGS

    assert TASK_REWARD_SCALINGS == REWARD_SCALINGS
    with pytest.raises(ValueError, match="reward_scaling must be one of"):
        UAVTask.PAPER.get_task({"reward_scaling": "auto"})
    with pytest.raises(ValueError, match="normalize_observations must be true or false"):
        UAVTask.PAPER.get_task({"normalize_observations": "yes"})


def test_the_cli_refuses_a_bad_setting_with_one_line(tmp_path, capsys):
    rc = main(["train", "--engine", "benchmarl", "--reward-scaling", "auto", "--out",
               str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and "reward_scaling must be one of" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("algorithm", ["mappo", "ippo"])
def test_the_settings_reach_benchmarl(tmp_path, algorithm):
    """Each setting of the recipe where BenchMARL and TorchRL read it: the reward scaler
    and the observation normaliser among the env's transforms (the scaler with our
    gamma), the loss's advantage normalisation, the gradient clip, MAPPO's critic (a
    value per UAV: BenchMARL's share_param_critic off); and the other way round."""
    require("benchmarl", "marl")
    from agents.training.benchmarl_train import (
        BenchMARLTrainConfig,
        build_experiment,
        env_transform,
    )
    from agents.training.torchrl_obs_norm import ObservationMeanStd
    from agents.training.torchrl_return_scaling import ReturnStdScaling

    small = {"total_steps": 1024, "num_envs": 8, "train_batch_size": 1024,
             "batch_size": 256, "net_arch": (16, 16), "algorithm": algorithm}
    for i, (scaling, norm, clip, critic) in enumerate([("return_std", True, 0.5, "per_uav"),
                                                       ("none", False, 0.0, "team")]):
        config = BenchMARLTrainConfig(**small, gamma=0.97, reward_scaling=scaling,
                                      normalize_advantage=norm, grad_clip=clip,
                                      mappo_critic=critic, normalize_observations=norm)
        (tmp_path / str(i)).mkdir()
        experiment = build_experiment(config, tmp_path / str(i))
        scalers = [t for t in experiment.collector.env.transform
                   if isinstance(t, ReturnStdScaling)]
        assert [s.gamma for s in scalers] == ([0.97] if scaling == "return_std" else [])
        assert (env_transform(experiment, ObservationMeanStd) is not None) is norm
        assert experiment.losses["uavs"].normalize_advantage is norm
        assert experiment.config.clip_grad_norm
        assert experiment.config.clip_grad_val == (clip or None)
        if algorithm == "mappo":
            assert experiment.algorithm.share_param_critic is (critic == "team")


def test_the_normalisers_are_checkpointed_and_restored(trained, tmp_path):
    """The reward scaler's and the observation normaliser's statistics are in BenchMARL's
    checkpoint (the collector's env state) and a resumed experiment starts from them."""
    import torch

    from agents.training.benchmarl_train import (
        BenchMARLTrainConfig,
        build_experiment,
        env_transform,
        last_checkpoint,
    )
    from agents.training.torchrl_obs_norm import ObservationMeanStd
    from agents.training.torchrl_return_scaling import ReturnStdScaling

    ck = last_checkpoint(trained)
    saved = torch.load(ck, weights_only=False)["collector"]["env_state_dict"]
    assert set(saved) == {"transforms.0.count", "transforms.0.mean", "transforms.0.var",
                          "transforms.1.stats"}
    assert saved["transforms.1.stats"][0] > 1000 and saved["transforms.0.count"] > 1000
    config = BenchMARLTrainConfig.from_json(json.loads((trained / "config.json").read_text()))
    experiment = build_experiment(config, tmp_path, ck)
    norm = env_transform(experiment, ObservationMeanStd)
    scaler = env_transform(experiment, ReturnStdScaling)
    assert torch.equal(scaler.stats, saved["transforms.1.stats"])
    for key in ("count", "mean", "var"):
        assert torch.equal(getattr(norm, key), saved[f"transforms.0.{key}"])
