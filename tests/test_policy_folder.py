"""Policy folders load without unpickling: doctored folders whose pickles would run code
(they create a marker file) are refused with a clear error and the marker never appears;
the older pickled format loads only with the explicit opt-in."""

from __future__ import annotations

import base64
import json
import pickle
import shutil
import zipfile

import numpy as np
import pytest
from optional_deps import require
from pickle_payload import Marker

require("stable_baselines3", "rl")

from agents.acting.policy_folder import UnsafePolicyError  # noqa: E402
from agents.acting.ppo_agent import PPOAgent  # noqa: E402
from agents.cli import main  # noqa: E402

TINY = ["--total-steps", "1024", "--n-scenarios", "2", "--n-steps", "64", "--batch-size",
        "256", "--n-epochs", "1", "--eval-every", "512", "--eval-episodes", "1",
        "--checkpoint-every", "512", "--no-progress"]
OBS = np.random.default_rng(0).uniform(-1, 1, (5, 30)).astype(np.float32)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("policy") / "run"
    assert main(["train", *TINY, "--out", str(out)]) == 0
    return out


def _rewrite_zip(path, change) -> None:
    """Rewrite the archive at ``path`` with ``change(entries)`` (name -> bytes)."""
    with zipfile.ZipFile(path) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    change(entries)
    with zipfile.ZipFile(path, "w") as z:
        for name, data in entries.items():
            z.writestr(name, data)


def test_a_pickled_folder_is_refused_and_its_code_never_runs(trained, tmp_path, capsys):
    folder = tmp_path / "legacy"
    shutil.copytree(trained, folder)
    (folder / "policy.json").unlink()
    (folder / "vecnormalize.npz").unlink()
    marker = tmp_path / "ran"
    (folder / "vecnormalize.pkl").write_bytes(pickle.dumps(Marker(marker)))
    with pytest.raises(UnsafePolicyError, match=r"pickled format.*--trust-pickle"):
        PPOAgent.load(folder)
    out = tmp_path / "eval"
    assert main(["evaluate", "--agents", f"ppo={folder}", "--episodes", "1", "--workers", "1",
                 "--out", str(out), "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert "uav-tw evaluate: error: agent 'ppo=" in err and "--trust-pickle" in err
    assert not marker.exists() and not out.exists()
    # the payload is real: the explicit opt-in unpickles it
    with pytest.raises(AttributeError):
        PPOAgent.load(folder, trust_pickle=True)
    assert marker.exists()


def test_model_zip_pickled_entries_are_replaced_never_unpickled(trained, tmp_path):
    folder = tmp_path / "doctored"
    shutil.copytree(trained, folder)
    marker = tmp_path / "ran"
    payload = base64.b64encode(pickle.dumps(Marker(marker))).decode()

    def poison_known(entries):
        data = json.loads(entries["data"])
        for key in ("observation_space", "policy_class", "lr_schedule", "_last_obs"):
            data[key][":serialized:"] = payload
        entries["data"] = json.dumps(data).encode()

    _rewrite_zip(folder / "model.zip", poison_known)
    agent = PPOAgent.load(folder)  # every pickled entry is replaced from policy.json
    np.testing.assert_array_equal(agent.act_array(OBS), PPOAgent.load(trained).act_array(OBS))
    assert not marker.exists()

    def add_unknown(entries):
        data = json.loads(entries["data"])
        data["evil"] = {":type:": "<class 'object'>", ":serialized:": payload}
        entries["data"] = json.dumps(data).encode()

    _rewrite_zip(folder / "model.zip", add_unknown)
    with pytest.raises(UnsafePolicyError, match=r"pickled entries \['evil'\].*refused"):
        PPOAgent.load(folder)
    assert not marker.exists()
    pickle.loads(base64.b64decode(payload))  # the payload is real
    assert marker.exists()


def test_weights_that_are_not_plain_tensors_are_refused(trained, tmp_path):
    folder = tmp_path / "doctored"
    shutil.copytree(trained, folder)
    marker = tmp_path / "ran"
    evil = tmp_path / "evil.pth"
    import torch

    torch.save({"mlp_extractor.policy_net.0.weight": Marker(marker)}, evil)
    _rewrite_zip(folder / "model.zip",
                 lambda entries: entries.__setitem__("policy.pth", evil.read_bytes()))
    with pytest.raises(UnsafePolicyError, match="weights are not plain tensors"):
        PPOAgent.load(folder)
    assert not marker.exists()


def test_a_trusted_pickled_folder_loads_with_the_opt_in(trained, tmp_path, capsys):
    """A folder of the older format (SB3's VecNormalize.save) loads with trust_pickle
    and flies as the data-format folder does; ``evaluate --trust-pickle`` takes it."""
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.training.sb3_vec_env import UAVVecEnv

    folder = tmp_path / "legacy"
    shutil.copytree(trained, folder)
    safe = PPOAgent.load(trained)
    vn = VecNormalize(UAVVecEnv(1, seed=0))
    vn.obs_rms = safe.obs_rms
    vn.save(str(folder / "vecnormalize.pkl"))
    (folder / "policy.json").unlink()
    (folder / "vecnormalize.npz").unlink()
    with pytest.raises(UnsafePolicyError):
        PPOAgent.load(folder)
    np.testing.assert_array_equal(PPOAgent.load(folder, trust_pickle=True).act_array(OBS),
                                  safe.act_array(OBS))
    out = tmp_path / "eval"
    assert main(["evaluate", "--agents", f"ppo={folder}", "--episodes", "1", "--workers", "1",
                 "--out", str(out), "--no-figures", "--trust-pickle"]) == 0
    assert json.loads((out / "config.json").read_text())["trust_pickle"] is True
    capsys.readouterr()


def test_doctored_statistics_and_metadata_are_refused(trained, tmp_path):
    folder = tmp_path / "doctored"
    shutil.copytree(trained, folder)
    with np.load(folder / "vecnormalize.npz") as f:
        stats = dict(f)
    np.savez(folder / "vecnormalize.npz", **{**stats, "obs_mean": np.zeros(5)})
    with pytest.raises(ValueError, match=r"obs_mean has shape \(5,\), the model observes 30"):
        PPOAgent.load(folder)
    np.savez(folder / "vecnormalize.npz", **{**stats, "obs_mean": np.array([object()] * 30)})
    with pytest.raises(ValueError, match="not readable statistics"):
        PPOAgent.load(folder)
    np.savez(folder / "vecnormalize.npz", **stats)
    meta = json.loads((folder / "policy.json").read_text())
    (folder / "policy.json").write_text(json.dumps({**meta, "clip_obs": "x"}))
    with pytest.raises(ValueError, match="clip_obs must be a finite number"):
        PPOAgent.load(folder)


def test_evaluate_loads_a_trained_folder_without_any_opt_in(trained, tmp_path, capsys):
    import torch

    out = tmp_path / "eval"
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        assert main(["evaluate", "--agents", f"ppo={trained}", "--episodes", "1", "--workers",
                     "1", "--out", str(out), "--no-figures"]) == 0
        assert torch.get_num_threads() == 1  # a policy acts on one torch thread
    finally:
        torch.set_num_threads(before)
    assert "trust_pickle" not in json.loads((out / "config.json").read_text())
    assert "ppo=" in (out / "comparison.md").read_text()
    capsys.readouterr()


def test_a_checkpoint_with_missing_entries_gives_way_to_the_one_before(trained, tmp_path):
    import torch

    from agents.training import ppo_checkpoint

    folder = tmp_path / "checkpoints"
    shutil.copytree(trained / "checkpoints", folder)
    (newest_steps, newest), (older_steps, _) = reversed(
        ppo_checkpoint.checkpoint_files(folder))
    state = torch.load(newest, weights_only=True)
    del state["optimizer"]
    torch.save(state, newest)
    said = []
    path, state = ppo_checkpoint.load_latest(folder, said.append)
    assert state["num_timesteps"] == older_steps < newest_steps
    assert said == [f"checkpoint {newest} is unreadable (entries ['optimizer'] missing);"
                    " falling back to the one before"]
    path.write_bytes(b"")
    with pytest.raises(ValueError, match="no readable checkpoint in"):
        ppo_checkpoint.load_latest(folder, said.append)
