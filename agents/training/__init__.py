"""What trains: the SB3 PPO trainer (:mod:`.ppo`, its settings :mod:`.ppo_settings`,
callbacks :mod:`.ppo_callbacks` and checkpoints :mod:`.ppo_checkpoint`), the batched SB3
``VecEnv`` (:mod:`.sb3_vec_env`), the SuperSuit route (:mod:`.supersuit_route`) and
RLlib's PPO (:mod:`.rllib_env`, :mod:`.rllib_obs_filter`, :mod:`.rllib_ppo`). Importing
the package itself imports none of SB3, torch or ray."""
