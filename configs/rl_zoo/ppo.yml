# RL Zoo hyperparameters for RehabCircle-v0 (configs/ppo.yaml):
#   python -m rl_zoo3.train --algo ppo --env RehabCircle-v0 --gym-packages rehab_gym \
#       --conf-file configs/rl_zoo/ppo.yml
RehabCircle-v0:
  n_envs: 8
  n_timesteps: !!float 2e5
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
# RehabCircle-v1 with an 8-observation history (configs/ppo_stack_v1.yaml):
#   python -m rl_zoo3.train --algo ppo --env RehabCircle-v1 --gym-packages rehab_gym \
#       --conf-file configs/rl_zoo/ppo.yml
RehabCircle-v1:
  n_envs: 2
  n_timesteps: !!float 1.2e5
  policy: 'MlpPolicy'
  normalize: true
  frame_stack: 8
  n_steps: 1200
  batch_size: 300
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
