# RL Zoo hyperparameters for RehabCircle-v0:
#   python -m rl_zoo3.train --algo ppo --env RehabCircle-v0 --gym-packages rehab_gym \
#       --conf-file configs/rl_zoo/ppo.yml
RehabCircle-v0:
  n_envs: 2
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
