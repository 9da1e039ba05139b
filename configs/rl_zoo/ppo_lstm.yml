# RL Zoo hyperparameters for RehabCircle-v1 (RecurrentPPO; configs/recurrentppo_v1.yaml):
#   python -m rl_zoo3.train --algo ppo_lstm --env RehabCircle-v1 --gym-packages rehab_gym \
#       --conf-file configs/rl_zoo/ppo_lstm.yml
RehabCircle-v1:
  n_envs: 2
  n_timesteps: !!float 2e5
  policy: 'MlpLstmPolicy'
  normalize: true
  n_steps: 600
  batch_size: 300
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(lstm_hidden_size=64, net_arch=[64], log_std_init=-1.0)"
