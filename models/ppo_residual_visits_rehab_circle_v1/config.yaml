# PPO on RehabCircle-v1 as a residual policy about the population centre (as
# configs/ppo_residual_v1.yaml), with the other memory: the session's visit summary
# (rehab_gym/wrappers/visit_summary.py, every measurement so far) instead of the frame
# stack of 8, so that the two residual runs differ by their memory only.
#   rehab-gym train --config configs/ppo_residual_visits_v1.yaml --seeds 0,1,2
name: ppo_residual_visits_rehab_circle_v1
algo: ppo
total_timesteps: 120000      # environment decisions (0.1 s each)
env_id: RehabCircle-v1
n_envs: 8                    # 8 sessions side by side (batched: one process)
vec_env: batched
seed: 0
train_patients: train
eval_patients: validation    # all 8, the same sessions at every evaluation
eval_freq: 20000
eval_sessions_per_patient: 1
eval_at_start: true          # the untrained policy plays the population centre: a candidate too
checkpoint_freq: 20000
normalize: true
visit_summary: true          # 3 x 3 x 3 cells, min_visits 5
residual_center: population
residual_scale: 2.0
env:
  session_s: 60.0
hyperparameters:
  n_steps: 300                # per session: 8 x 300 = 2400 decisions an update
  batch_size: 300
  n_epochs: 5
  learning_rate: 0.0001
  target_kl: 0.02
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
  sde_sample_freq: -1          # one noise draw per session and rollout (30 s)
policy_kwargs:
  net_arch: [64, 64]
  log_std_init: -2.7           # exp(-2.7) x 2 = 0.13 of the region's half-width, as the stack's
