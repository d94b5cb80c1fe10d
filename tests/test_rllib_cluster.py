"""Scale-out shown: RLlib trains on a real two-node Ray cluster started on this machine
(loopback), its env runners placed on the second node by a custom resource.

Marked ``rllib``: it needs ``ray[rllib]`` (the second CI venv).
"""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.rllib


def test_env_runners_on_the_second_node_sample_the_training(tmp_path):
    import ray
    from ray.cluster_utils import Cluster

    from agents.training.rllib_ppo import RLlibTrainConfig, _agent_steps

    if ray.is_initialized():
        ray.shutdown()
    cluster = Cluster(initialize_head=True,
                      head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        second = cluster.add_node(num_cpus=2, resources={"uav_runner_node": 2})
        ray.init(address=cluster.address, logging_level="ERROR", log_to_driver=False)
        head = ray.get_runtime_context().get_node_id()
        assert second.node_id != head and len([n for n in ray.nodes() if n["Alive"]]) == 2
        config = RLlibTrainConfig(num_env_runners=2, num_envs_per_env_runner=2,
                                  train_batch_size=400, batch_size=200, n_epochs=1,
                                  net_arch=(8,), reward_scaling="return_std"
                                  ).algorithm_config()
        config.env_runners(num_cpus_per_env_runner=1,
                           custom_resources_per_env_runner={"uav_runner_node": 1})
        algo = config.build_algo()
        try:
            steps = [_agent_steps(algo.train()) for _ in range(2)]
            nodes = algo.env_runner_group.foreach_env_runner(
                lambda runner: (ray.get_runtime_context().get_node_id(),
                                runner.env.n_slots, runner.uav_steps_sampled),
                local_env_runner=False)
            local = algo.env_runner_group.local_env_runner
            (scaler,) = [p for p in local._env_to_module.connectors
                         if type(p).__name__ == "ReturnScaler"]
            merged = scaler.stats[0]
        finally:
            algo.stop()
    finally:
        ray.shutdown()
        cluster.shutdown()
    assert len(nodes) == 2
    assert {node for node, _, _ in nodes} == {second.node_id}  # both on the second node
    assert all(slots == 8 for _, slots, _ in nodes)  # 2 scenarios x 4 UAVs each
    assert all(n >= 400 for n in steps)
    # every sample came from them: each sampled, and together all the training's steps
    assert all(n > 0 for _, _, n in nodes) and sum(n for _, _, n in nodes) == sum(steps)
    # the driver (head node) samples nothing: its local env runner has no env; the reward
    # scaler's statistics it holds are the runners' merged: one return per UAV-step
    assert local.env is None
    assert merged == pytest.approx(1e-4 + sum(steps))
