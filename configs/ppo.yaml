# PPO on RehabCircle-v0: `rehab-gym train --config configs/ppo.yaml`
name: ppo_rehab_circle
algo: ppo
total_timesteps: 200000      # environment decisions (0.1 s each)
env_id: RehabCircle-v0
n_envs: 8                    # sessions stepped side by side (batched: on the machine's cores)
vec_env: batched             # one process, intervals on threads (or subproc, dummy)
seed: 0
train_patients: train        # 64 patients, drawn per episode
eval_patients: validation    # 8 patients, never the held-out test set
eval_freq: 20000
eval_sessions_per_patient: 1  # each of the 8 validation patients, the same sessions every time
checkpoint_freq: 20000
normalize: true              # VecNormalize on observations (and rewards while training)
env:
  session_s: 60.0
hyperparameters:
  n_steps: 256               # per session: 8 x 256 = 2048 decisions per update
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
policy_kwargs:
  net_arch: [64, 64]
  log_std_init: -1.0
