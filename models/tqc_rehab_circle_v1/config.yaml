# TQC (sb3-contrib) on RehabCircle-v1: the off-policy comparison.
#   rehab-gym train --config configs/tqc_v1.yaml --seeds 0,1,2
# A starting point: these values are SAC's usual ones, not tuned on this task. The
# budget is what fits about 12 min of this 2-core machine per seed.
name: tqc_rehab_circle_v1
algo: tqc
total_timesteps: 36000       # about 12 min on a 2-core machine (a gradient step per 2 decisions)
env_id: RehabCircle-v1
n_envs: 2
vec_env: batched
seed: 0
train_patients: train
eval_patients: validation
eval_freq: 6000
eval_sessions_per_patient: 1
checkpoint_freq: 6000
normalize: true
frame_stack: 8               # the same 0.8 s history as configs/ppo_stack_v1.yaml
env:
  session_s: 60.0
hyperparameters:
  learning_rate: 0.0003
  buffer_size: 36000
  batch_size: 256
  learning_starts: 2000
  train_freq: 600            # collect a whole session in each env (SB3 allows episodes with one env only)
  gradient_steps: 600        # then one gradient step per 2 decisions
  use_sde: true              # gSDE, one noise draw per collection: a session (see configs/ppo_stack_v1.yaml)
  gamma: 0.99
  top_quantiles_to_drop_per_net: 2
policy_kwargs:
  net_arch: [64, 64]
  n_critics: 2
  log_std_init: -2.0
