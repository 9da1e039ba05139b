# PPO on RehabCircle-v1 with the session's visit summary (rehab_gym/wrappers/visit_summary.py):
# the MLP policy sees, beside the observation, the share of the session spent in each of
# 3 x 3 x 3 cells of the centre region, each cell's mean N_EMG/MVC against the session's
# mean, and the best cell visited for at least 0.5 s. Where the frame stack shows the last
# 0.8 s, this hands the policy every measurement of the session so far, so it can compare
# places it visited a minute apart. Everything else is ppo_stack_v1.yaml's, so the two
# runs differ only by the form of the memory.
#   rehab-gym train --config configs/ppo_visits_v1.yaml --seeds 0,1,2
name: ppo_visits_rehab_circle_v1
algo: ppo
total_timesteps: 120000      # environment decisions (0.1 s each): about 15 min here
env_id: RehabCircle-v1
n_envs: 2                    # sessions stepped side by side
vec_env: batched             # one process, intervals on threads
seed: 0
train_patients: train        # 64 patients, drawn per episode
eval_patients: validation    # all 8, the same sessions at every evaluation
eval_freq: 20000
eval_sessions_per_patient: 1
checkpoint_freq: 20000
normalize: true
frame_stack: 1
visit_summary: true          # the default grid, 3 x 3 x 3 cells
env:
  session_s: 60.0
hyperparameters:
  n_steps: 1200              # per worker: two whole sessions per rollout
  batch_size: 300
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99                # a better centre pays within seconds of reaching it
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
  sde_sample_freq: -1         # one noise draw per rollout: a consistent direction
policy_kwargs:
  net_arch: [64, 64]
  log_std_init: -2.0
