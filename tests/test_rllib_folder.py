"""``rllib=DIR`` is read from data files only: nothing is unpickled without
``--trust-pickle``, doctored and corrupt files are refused with one line.

Marked ``rllib``: they need ``ray[rllib]`` (the second CI venv).
"""

from __future__ import annotations

import pickle
import shutil

import numpy as np
import pytest
from pickle_payload import Marker

pytestmark = pytest.mark.rllib

from agents.acting.policy_folder import UnsafePolicyError  # noqa: E402
from agents.cli import main  # noqa: E402
from uav_timewindow_env import parallel_env  # noqa: E402

TINY = ["--engine", "rllib", "--total-steps", "1", "--train-batch-size", "200",
        "--batch-size", "128", "--n-epochs", "1", "--net-arch", "16,16",
        "--num-envs-per-env-runner", "2", "--no-progress"]
OBS = np.random.default_rng(0).uniform(-1, 1, (5, 30)).astype(np.float32)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A tiny run of each route: ``{"batched": DIR, "pettingzoo": DIR}`` (the pettingzoo
    route's checkpoints have the layout of the older format's, a ``shared`` module)."""
    import ray

    found = {}
    ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
    try:
        for route in ("batched", "pettingzoo"):
            out = tmp_path_factory.mktemp("rllib") / route
            assert main(["train", *TINY, "--route", route, "--train-batch-size", "800",
                         "--out", str(out)]) == 0
            found[route] = out
    finally:
        ray.shutdown()
    return found


@pytest.fixture(scope="module")
def trained(runs):
    return runs["batched"]


@pytest.fixture(scope="module")
def trained_pz(runs):
    return runs["pettingzoo"]


def _copy(trained, tmp_path, name="copy"):
    folder = tmp_path / name
    shutil.copytree(trained, folder)
    return folder


def _evaluate(folder, tmp_path, capsys, *extra):
    out = tmp_path / "eval"
    rc = main(["evaluate", "--agents", f"rllib={folder}", "--episodes", "1", "--workers", "1",
               "--out", str(out), "--no-figures", *extra])
    return rc, capsys.readouterr().err


@pytest.mark.parametrize("route", ["batched", "pettingzoo"])
def test_a_trained_folder_is_read_from_data_files_and_flies(runs, tmp_path, route):
    from agents.acting.rllib_folder import FILTER_FILE, SPEC_FILE, WEIGHTS_FILE
    from agents.training.rllib_ppo import RLlibAgent

    trained = runs[route]
    for checkpoint in [trained / "checkpoint", *(trained / "checkpoints").glob("steps_*")]:
        for name in (SPEC_FILE, WEIGHTS_FILE, FILTER_FILE):
            assert (checkpoint / name).is_file(), (checkpoint, name)
    agent = RLlibAgent.load(trained)
    assert agent.obs_filter is not None and agent.obs_filter.running_stats.n > 0
    env = parallel_env(preset="paper")
    obs, _ = env.reset(seed=0)
    agent.reset(env)
    while env.agents:
        obs, *_ = env.step(agent.act(obs))
    if route == "batched":
        return
    # the same policy as RLlib's own (pickled) checkpoint gives, filter included
    folder = _copy(trained, tmp_path)
    for name in (SPEC_FILE, WEIGHTS_FILE, FILTER_FILE):
        (folder / "checkpoint" / name).unlink()
    legacy = RLlibAgent.load(folder, trust_pickle=True)
    assert np.array_equal(agent.normalise(OBS), legacy.normalise(OBS))
    assert np.array_equal(agent.act_array(OBS), legacy.act_array(OBS))


def test_an_older_checkpoint_is_refused_and_its_pickles_never_run(trained_pz, tmp_path,
                                                                 capsys):
    from agents.acting.rllib_folder import FILTER_FILE, SPEC_FILE, WEIGHTS_FILE
    from agents.training.rllib_ppo import RLlibAgent

    folder = _copy(trained_pz, tmp_path)
    checkpoint = folder / "checkpoint"
    for name in (SPEC_FILE, WEIGHTS_FILE, FILTER_FILE):
        (checkpoint / name).unlink()
    marker = tmp_path / "ran"
    pickles = list(checkpoint.rglob("*.pkl"))
    assert len(pickles) > 5
    for p in pickles:
        p.write_bytes(pickle.dumps(Marker(marker)))
    with pytest.raises(UnsafePolicyError, match=r"pickled format.*--trust-pickle"):
        RLlibAgent.load(folder)
    rc, err = _evaluate(folder, tmp_path, capsys)
    assert rc == 2 and "uav-tw evaluate: error: agent 'rllib=" in err and "--trust-pickle" in err
    assert len(err.strip().splitlines()) == 1
    assert not marker.exists() and not (tmp_path / "eval").exists()
    # the payload is real: the explicit opt-in unpickles it
    with pytest.raises(Exception):  # noqa: B017 - whatever RLlib makes of a file object
        RLlibAgent.load(folder, trust_pickle=True)
    assert marker.exists()


def test_doctored_pickles_beside_the_data_files_are_never_read(trained, tmp_path, capsys):
    from agents.training.rllib_ppo import RLlibAgent

    folder = _copy(trained, tmp_path)
    marker = tmp_path / "ran"
    for p in folder.rglob("*.pkl"):
        p.write_bytes(pickle.dumps(Marker(marker)))
    assert np.array_equal(RLlibAgent.load(folder).act_array(OBS),
                          RLlibAgent.load(trained).act_array(OBS))
    rc, _ = _evaluate(folder, tmp_path, capsys)
    assert rc == 0 and not marker.exists()


def test_weights_that_are_a_pickle_payload_are_refused(trained, tmp_path, capsys):
    import torch

    from agents.acting.rllib_folder import WEIGHTS_FILE
    from agents.training.rllib_ppo import RLlibAgent

    folder = _copy(trained, tmp_path)
    marker = tmp_path / "ran"
    weights = folder / "checkpoint" / WEIGHTS_FILE
    torch.save({"encoder": Marker(marker)}, weights)
    with pytest.raises(UnsafePolicyError, match=rf"{WEIGHTS_FILE}: not plain tensors"):
        RLlibAgent.load(folder)
    rc, err = _evaluate(folder, tmp_path, capsys)
    assert rc == 2 and WEIGHTS_FILE in err and len(err.strip().splitlines()) == 1
    assert not marker.exists()


@pytest.mark.parametrize("name,damage", [
    ("rllib_policy.pt", "truncate"), ("rllib_policy.pt", "garbage"),
    ("rllib_obs_filter.npz", "truncate"), ("rllib_obs_filter.npz", "garbage"),
    ("rllib_policy.json", "truncate"), ("rllib_policy.json", "garbage"),
])
def test_truncated_and_garbage_files_are_refused_with_one_line(trained, tmp_path, capsys,
                                                               name, damage):
    from agents.training.rllib_ppo import RLlibAgent

    folder = _copy(trained, tmp_path)
    path = folder / "checkpoint" / name
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2] if damage == "truncate"
                     else np.random.default_rng(1).bytes(len(data)))
    with pytest.raises(ValueError) as info:
        RLlibAgent.load(folder)
    message = str(info.value)
    assert str(path) in message and "\n" not in message
    rc, err = _evaluate(folder, tmp_path, capsys)
    assert rc == 2 and str(path) in err and len(err.strip().splitlines()) == 1


def test_statistics_and_spec_that_do_not_fit_are_refused(trained, tmp_path):
    import json

    from agents.acting.rllib_folder import FILTER_FILE, SPEC_FILE
    from agents.training.rllib_ppo import RLlibAgent

    folder = _copy(trained, tmp_path)
    path = folder / "checkpoint" / FILTER_FILE
    with np.load(path) as f:
        arrays = dict(f)
    np.savez(path.with_suffix(".tmp.npz"), **{**arrays, "mean_array": np.zeros(7)})
    path.with_suffix(".tmp.npz").replace(path)
    with pytest.raises(ValueError, match=r"mean_array must be 30 finite numbers"):
        RLlibAgent.load(folder)
    np.savez(path.with_suffix(".tmp.npz"), **{**arrays, "mean_array": np.array(
        [object()] * 30, dtype=object)})
    path.with_suffix(".tmp.npz").replace(path)
    with pytest.raises(ValueError, match=FILTER_FILE):  # an object array needs pickle
        RLlibAgent.load(folder)

    folder = _copy(trained, tmp_path, "copy2")
    spec_path = folder / "checkpoint" / SPEC_FILE
    spec = json.loads(spec_path.read_text())
    for bad, match in [({"module_class": "os.system"}, "module_class"),
                       ({"model_config": {**spec["model_config"], "fcnet_hiddens": [64]}},
                        "does not fit the module"),
                       ({"format": "other/1"}, "format must be")]:
        spec_path.write_text(json.dumps({**spec, **bad}))
        with pytest.raises(ValueError, match=match):
            RLlibAgent.load(folder)
