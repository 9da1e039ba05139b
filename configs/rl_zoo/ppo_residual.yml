# RL Zoo hyperparameters for RehabCircle-v1 as a residual about the population centre,
# with an 8-observation history (configs/ppo_residual_v1.yaml, the best agent measured):
#   python -m rl_zoo3.train --algo ppo --env RehabCircle-v1 --gym-packages rehab_gym \
#       --conf-file configs/rl_zoo/ppo_residual.yml
# RL Zoo has no evaluation of the untrained policy (the config's eval_at_start) and
# evaluates on sessions of its own choosing, not the 8 validation patients'.
RehabCircle-v1:
  n_envs: 8
  n_timesteps: !!float 1.2e5
  policy: 'MlpPolicy'
  normalize: true
  frame_stack: 8
  env_wrapper:
    - rehab_gym.agents.policies.population_residual:
        scale: 2.0
  n_steps: 300
  batch_size: 300
  n_epochs: 5
  learning_rate: !!float 1e-4
  target_kl: 0.02
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
  sde_sample_freq: -1
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.7)"
