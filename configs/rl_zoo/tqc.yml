# RL Zoo hyperparameters for RehabCircle-v1 (TQC; configs/tqc_v1.yaml):
#   python -m rl_zoo3.train --algo tqc --env RehabCircle-v1 --gym-packages rehab_gym \
#       --conf-file configs/rl_zoo/tqc.yml
RehabCircle-v1:
  n_envs: 2
  n_timesteps: !!float 3.6e4
  policy: 'MlpPolicy'
  normalize: true
  frame_stack: 8
  learning_rate: !!float 3e-4
  buffer_size: 36000
  batch_size: 256
  learning_starts: 2000
  train_freq: 600
  gradient_steps: 600
  use_sde: true
  gamma: 0.99
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: "dict(net_arch=[64, 64], n_critics=2, log_std_init=-2.0)"
