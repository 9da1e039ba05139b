# RecurrentPPO on RehabCircle-v1: an LSTM policy, so the agent can remember what it has
# measured where (the observation holds only this interval's EMG and a running mean).
#   rehab-gym train --config configs/recurrentppo_v1.yaml --seeds 0,1,2
# A starting point: these values are PPO's usual ones, not yet tuned on this task.
name: recurrentppo_rehab_circle_v1
algo: recurrentppo
total_timesteps: 200000      # environment decisions (0.1 s each)
env_id: RehabCircle-v1
n_envs: 2                    # sessions stepped side by side
vec_env: batched             # one process, intervals on threads (or subproc, dummy)
seed: 0
train_patients: train        # 64 patients, drawn per episode
eval_patients: validation    # all 8, the same sessions at every evaluation
eval_freq: 20000
eval_sessions_per_patient: 1
checkpoint_freq: 20000
normalize: true
env:
  session_s: 60.0
hyperparameters:
  n_steps: 600               # per worker: one whole session per rollout
  batch_size: 300
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.995               # a session is 600 decisions; adaptation pays late
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
policy_kwargs:
  lstm_hidden_size: 64
  net_arch: [64]
  log_std_init: -1.0
