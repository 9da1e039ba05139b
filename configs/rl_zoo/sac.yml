# RL Zoo hyperparameters for RehabCircle-v0 (SAC)
RehabCircle-v0:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 3e-4
  buffer_size: 100000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  policy_kwargs: "dict(net_arch=[64, 64])"
