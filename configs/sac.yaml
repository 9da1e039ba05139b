# SAC on RehabCircle-v0: `rehab-gym train --config configs/sac.yaml`
name: sac_rehab_circle
algo: sac
total_timesteps: 100000
env_id: RehabCircle-v0
n_envs: 2
vec_env: batched
seed: 0
train_patients: train
eval_patients: validation
eval_freq: 20000
eval_sessions_per_patient: 1  # each of the 8 validation patients, the same sessions every time
checkpoint_freq: 20000
normalize: true
env:
  session_s: 60.0
hyperparameters:
  learning_rate: 0.0003
  buffer_size: 100000
  batch_size: 256
  learning_starts: 2000
  train_freq: 2
  gradient_steps: 1
  gamma: 0.99
policy_kwargs:
  net_arch: [64, 64]
