"""The RLlib module's starting weights (``free_log_std``, ``log_std_init``,
``ortho_init``): set as asked, sent to every env runner before the first sample, and kept
in the policy's data files.

Marked ``rllib``: they need ``ray[rllib]`` (the second CI venv).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytestmark = pytest.mark.rllib

from agents.cli import main  # noqa: E402
from uav_timewindow_env import parallel_env  # noqa: E402

TINY = ["--engine", "rllib", "--total-steps", "1", "--train-batch-size", "200",
        "--batch-size", "128", "--n-epochs", "1", "--net-arch", "16,16",
        "--num-envs-per-env-runner", "2", "--no-progress"]


def _module(free_log_std: bool):
    import gymnasium as gym
    from ray.rllib.algorithms.ppo.ppo_catalog import PPOCatalog
    from ray.rllib.algorithms.ppo.torch.default_ppo_torch_rl_module import (
        DefaultPPOTorchRLModule,
    )
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    return RLModuleSpec(
        module_class=DefaultPPOTorchRLModule, catalog_class=PPOCatalog,
        observation_space=gym.spaces.Box(-1, 1, (30,), np.float32),
        action_space=gym.spaces.Box(-1, 1, (3,), np.float32),
        model_config={"fcnet_hiddens": [128, 64], "fcnet_activation": "tanh",
                      "vf_share_layers": False, "free_log_std": free_log_std}).build()


def _weights(module) -> dict[str, np.ndarray]:
    return {k: v.detach().numpy().copy() for k, v in module.state_dict().items()}


def test_the_initialisation_is_sb3s_orthogonal_one_with_the_given_log_std():
    from agents.training.rllib_ppo import RLlibTrainConfig, initialise_module

    module = _module(True)
    initialise_module(module, RLlibTrainConfig(free_log_std=True, log_std_init=-0.5,
                                               ortho_init=True))
    w = _weights(module)
    assert np.array_equal(w["pi.log_std"], np.full(3, -0.5, np.float32))
    # orthogonal with gain g: the rows (fewer than the columns) or the columns (fewer than
    # the rows) are orthonormal times g
    for name, gain in [("encoder.actor_encoder.net.mlp.0", math.sqrt(2)),  # 128 x 30
                       ("encoder.actor_encoder.net.mlp.2", math.sqrt(2)),  # 64 x 128
                       ("encoder.critic_encoder.net.mlp.0", math.sqrt(2)),
                       ("pi.net.mlp.0", 0.01), ("vf.net.mlp.0", 1.0)]:
        m = w[f"{name}.weight"].astype(np.float64)
        gram = m.T @ m if m.shape[0] >= m.shape[1] else m @ m.T
        assert np.allclose(gram, gain**2 * np.eye(len(gram)), atol=1e-5 * gain**2), name
        assert not w[f"{name}.bias"].any(), name


def test_without_the_settings_the_module_keeps_rllibs_initialisation():
    from agents.training.rllib_ppo import RLlibTrainConfig, initialise_module

    module = _module(False)
    before = _weights(module)
    initialise_module(module, RLlibTrainConfig(ortho_init=False))
    after = _weights(module)
    assert before.keys() == after.keys()
    assert all(np.array_equal(before[k], after[k]) for k in before)


@pytest.mark.parametrize("runners", [0, 1])
def test_every_env_runner_samples_with_the_learners_initial_weights(runners):
    import ray

    from agents.training.rllib_ppo import RLlibTrainConfig, _initialise

    config = RLlibTrainConfig(free_log_std=True, log_std_init=-0.7, ortho_init=True,
                              num_env_runners=runners, num_envs_per_env_runner=2,
                              train_batch_size=200, batch_size=100, net_arch=(16,))
    ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
    try:
        algo = config.algorithm_config().build_algo()
        try:
            _initialise(algo, config)
            learner = {k: np.asarray(v) for k, v in
                       algo.learner_group.get_weights()[config.module_id].items()}
            if runners:
                runner = algo.env_runner_group.foreach_env_runner(
                    lambda r: {k: v.numpy() for k, v in r.module.state_dict().items()},
                    local_env_runner=False)[0]
            else:
                runner = _weights(algo.env_runner_group.local_env_runner.module)
        finally:
            algo.stop()
    finally:
        ray.shutdown()
    assert np.array_equal(learner["pi.log_std"], np.full(3, -0.7, np.float32))
    for name in ("pi.log_std", "pi.net.mlp.0.weight", "encoder.actor_encoder.net.mlp.0.weight"):
        assert np.array_equal(runner[name], learner[name]), name


def test_a_log_std_init_without_a_free_log_std_is_refused(capsys):
    from agents.training.rllib_ppo import RLlibTrainConfig

    with pytest.raises(ValueError, match=r"log_std_init=-0.5 .* needs free_log_std=True"):
        RLlibTrainConfig(log_std_init=-0.5)
    with pytest.raises(ValueError, match=r"log_std_init must be a number in \[-20, 2\]"):
        RLlibTrainConfig(free_log_std=True, log_std_init=math.nan)
    assert main(["train", "--engine", "rllib", "--free-log-std", "--log-std-init", "5"]) == 2
    err = capsys.readouterr().err
    assert "log_std_init must be a number in [-20, 2], got 5.0" in err
    assert len(err.strip().splitlines()) == 1


def test_a_free_log_std_policy_is_kept_and_flown_from_its_data_files(tmp_path):
    import ray

    from agents.acting.rllib_folder import SPEC_FILE
    from agents.training.rllib_ppo import RLlibAgent

    ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
    try:
        for name, flags in [("free", ["--free-log-std", "--log-std-init", "-0.5"]),
                            ("net", ["--ortho-init", "false"])]:
            assert main(["train", *TINY, *flags, "--out", str(tmp_path / name)]) == 0
    finally:
        ray.shutdown()
    spec_path = tmp_path / "free" / "checkpoint" / SPEC_FILE
    assert json.loads(spec_path.read_text())["model_config"]["free_log_std"] is True
    agent = RLlibAgent.load(tmp_path / "free")
    log_std = agent.module.pi.log_std.detach().numpy()
    assert log_std.shape == (3,) and np.all(np.abs(log_std + 0.5) < 0.05)  # one update
    env = parallel_env(preset="paper")
    obs, _ = env.reset(seed=0)
    agent.reset(env)
    while env.agents:
        obs, *_ = env.step(agent.act(obs))
    # a spec written before free_log_std existed reads as a network-output log std
    old = tmp_path / "net" / "checkpoint" / SPEC_FILE
    spec = json.loads(old.read_text())
    assert spec["model_config"].pop("free_log_std") is False
    old.write_text(json.dumps(spec))
    RLlibAgent.load(tmp_path / "net")
    spec["model_config"]["free_log_std"] = "yes"
    old.write_text(json.dumps(spec))
    with pytest.raises(ValueError, match="free_log_std must be true or false"):
        RLlibAgent.load(tmp_path / "net")
