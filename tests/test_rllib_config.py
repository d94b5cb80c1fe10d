"""Every setting of the RLlib ablation is a ``train --engine rllib`` flag that reaches
RLlib's ``AlgorithmConfig``; the ablation runs end to end at a tiny size.

Marked ``rllib``: they need ``ray[rllib]`` (the second CI venv).
"""

from __future__ import annotations

import json
import math

import pytest

pytestmark = pytest.mark.rllib

from agents.cli import main  # noqa: E402


def _pieces(config) -> list[str]:
    make = config._env_to_module_connector
    return [] if make is None else [type(p).__name__ for p in make()]


def _runner(config) -> str:
    """The env runner RLlib builds: the one set, or its multi-agent one."""
    if config.env_runner_cls is not None:
        return config.env_runner_cls.__name__
    return "MultiAgentEnvRunner" if config.is_multi_agent else "SingleAgentEnvRunner"


# flag, value, what RLlib's AlgorithmConfig holds then, the default's value
SETTINGS = [
    ("--learning-rate", "5e-05", lambda c: c.lr, 5e-4),
    ("--n-epochs", "5", lambda c: c.num_epochs, 3),
    ("--gae-lambda", "1.0", lambda c: c.lambda_, 0.95),
    ("--use-kl-loss", None, lambda c: c.use_kl_loss, False),
    ("--kl-coeff", "0.5", lambda c: c.kl_coeff, 0.2),
    ("--vf-clip-param", "10", lambda c: c.vf_clip_param, math.inf),
    ("--grad-clip", "0", lambda c: (c.grad_clip, c.grad_clip_by), (0.5, "global_norm")),
    ("--vf-share-layers", None, lambda c: c.rl_module_spec.model_config["vf_share_layers"],
     False),
    ("--reward-scaling", "none", _pieces, ["SharedMeanStdFilter", "ReturnScaler"]),
    ("--normalize-observations", "false", _pieces, ["SharedMeanStdFilter", "ReturnScaler"]),
    ("--normalize-actions", "false", lambda c: c.normalize_actions, True),
    ("--clip-actions", None, lambda c: c.clip_actions, False),
    ("--num-envs-per-env-runner", "16", lambda c: c.num_envs_per_env_runner, 64),
    ("--route", "pettingzoo", _runner, "BatchedEnvRunner"),
    ("--free-log-std", None, lambda c: c.rl_module_spec.model_config["free_log_std"], False),
    ("--learner-batch", "rllib",
     lambda c: (c.add_default_connectors_to_learner_pipeline, c._learner_connector is None),
     (False, False)),
    ("--bootstrap-rows", "false",
     lambda c: c._learner_connector.keywords["bootstrap_rows"], True),
]
CHANGED = {"--learning-rate": 5e-5, "--n-epochs": 5, "--gae-lambda": 1.0, "--use-kl-loss": True,
           "--kl-coeff": 0.5, "--vf-clip-param": 10.0,
           "--grad-clip": (None, "global_norm"), "--vf-share-layers": True,
           "--reward-scaling": ["SharedMeanStdFilter"],
           "--normalize-observations": ["ReturnScaler"], "--normalize-actions": False,
           "--clip-actions": True, "--num-envs-per-env-runner": 16,
           "--route": "MultiAgentEnvRunner", "--free-log-std": True,
           "--learner-batch": (True, True), "--bootstrap-rows": False}


def _captured(monkeypatch, tmp_path, extra):
    """The RLlibTrainConfig ``train --engine rllib`` would train with (training itself
    replaced by a recorder)."""
    seen = {}

    def record(config, out, **kwargs):
        seen["config"] = config
        return out

    monkeypatch.setattr("agents.training.rllib_ppo.train_rllib", record)
    assert main(["train", "--engine", "rllib", "--no-progress", "--out",
                 str(tmp_path / "rl"), *extra]) == 0
    return seen["config"]


@pytest.mark.parametrize("flag,value,read,default", SETTINGS, ids=[s[0] for s in SETTINGS])
def test_each_ablation_flag_reaches_rllibs_config(monkeypatch, tmp_path, flag, value, read,
                                                  default):
    assert read(_captured(monkeypatch, tmp_path, []).algorithm_config()) == default
    given = [flag] if value is None else [flag, value]  # a field False by default: a switch
    assert read(_captured(monkeypatch, tmp_path, given).algorithm_config()) == CHANGED[flag]


def test_the_initialisation_flags_and_step_budget_reach_the_run(monkeypatch, tmp_path):
    """``ortho_init``, ``free_log_std`` and ``log_std_init`` act on the built module
    (:func:`agents.training.rllib_ppo.initialise_module`, tests/test_rllib_init.py), so
    here they are checked on the run's config, with the default budget."""
    config = _captured(monkeypatch, tmp_path, [])
    assert (config.ortho_init, config.free_log_std, config.log_std_init) == (True, False, 0.0)
    assert config.total_steps == 2_200_000
    config = _captured(monkeypatch, tmp_path, ["--ortho-init", "false", "--free-log-std",
                                               "--log-std-init", "-0.3"])
    assert (config.ortho_init, config.free_log_std, config.log_std_init) == (False, True, -0.3)
    assert config.algorithm_config().rl_module_spec.model_config["free_log_std"] is True


def test_a_run_from_before_the_initialisation_settings_resumes(tmp_path):
    """An RLlib run stored before ``free_log_std``, ``log_std_init``, ``ortho_init``,
    ``learner_batch`` and ``bootstrap_rows`` reads with RLlib's initialisation, pipeline
    and batch (how it was trained); it resumes given ``--ortho-init false``, on either
    learner batch (the same batch), and the refusal without it names the setting."""
    from agents.training.rllib_ppo import RLlibTrainConfig

    old = RLlibTrainConfig(ortho_init=False).to_json()
    for name in ("free_log_std", "log_std_init", "ortho_init", "learner_batch",
                 "bootstrap_rows"):
        del old[name]
    (tmp_path / "config.json").write_text(json.dumps({"engine": "rllib", **old}))
    stored = RLlibTrainConfig.from_json(old)
    assert (stored.ortho_init, stored.free_log_std, stored.learner_batch,
            stored.bootstrap_rows) == (False, False, "rllib", True)
    for batch in ("flights", "rllib"):
        RLlibTrainConfig(ortho_init=False, learner_batch=batch).check_run_folder(
            tmp_path, True, "rllib", "checkpoint")
    with pytest.raises(ValueError, match=r"'ortho_init': \(False, True\)"):
        RLlibTrainConfig().check_run_folder(tmp_path, True, "rllib", "checkpoint")


def test_bad_settings_are_refused_with_one_line(capsys):
    for args, text in [(["--vf-clip-param", "0"], "vf_clip_param must be a number > 0"),
                       (["--grad-clip", "-1"], "grad_clip must be a finite number >= 0"),
                       (["--route", "pettingzoo", "--reward-scaling", "return_std"],
                        "reward_scaling='return_std' needs route='batched'")]:
        assert main(["train", "--engine", "rllib", *args]) == 2
        err = capsys.readouterr().err
        assert text in err and len(err.strip().splitlines()) == 1
    with pytest.raises(SystemExit):
        main(["train", "--engine", "rllib", "--route", "gym"])
    assert "invalid choice: 'gym'" in capsys.readouterr().err


def test_the_ablation_trains_evaluates_and_writes_its_table(tmp_path):
    import ray

    from agents.measuring.rllib_ablation import VARIANTS, run_ablation
    from agents.training.rllib_ppo import RLlibTrainConfig

    for changes in VARIANTS.values():  # every row is a valid config
        RLlibTrainConfig(**changes)
    tiny = RLlibTrainConfig(train_batch_size=400, batch_size=200, n_epochs=1, net_arch=(8,),
                            num_envs_per_env_runner=2)
    ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
    try:
        results = run_ablation(tmp_path, total_steps=1, seed=0, eval_seeds=(2024, 99),
                               episodes=1, rows=("baseline", "kl_loss_rllib"), workers=1,
                               progress=False, base=tiny)
        stored = json.loads((tmp_path / "kl_loss_rllib" / "config.json").read_text())
        assert stored["use_kl_loss"] is True and stored["train_batch_size"] == 400
        again = run_ablation(tmp_path, total_steps=1, seed=0, eval_seeds=(2024, 99),
                             episodes=1, rows=("baseline", "kl_loss_rllib"), workers=1,
                             progress=False, base=tiny)  # nothing trained again
    finally:
        ray.shutdown()
    assert [r["row"] for r in results] == ["baseline", "kl_loss_rllib"]
    assert [r["wall_time_s"] for r in again] == [r["wall_time_s"] for r in results]
    table = (tmp_path / "ablation.md").read_text().splitlines()
    assert table[0].startswith("| row | change | on time, seed 2024 (95% CI) | on time, seed 99")
    assert table[2].startswith("| baseline | (defaults) |")
    assert table[3].startswith("| kl_loss_rllib | use_kl_loss=True |")
    with pytest.raises(ValueError, match="unknown"):
        run_ablation(tmp_path, rows=("lr",), base=tiny)
