# PPO on RehabCircle-v1 deciding once a second, with the session's visit summary
# (rehab_gym/wrappers/visit_summary.py). A session is then 60 decisions instead of 600, so
# what a move brings is credited over tens of steps, not hundreds, and each
# observation's N_EMG is a mean over 1 s. The trained model is played at the contest's
# 0.1 s decisions by holding its action for 10 of them (TrainedPolicy.for_env), which
# `rehab-gym compare` does by itself.
#   rehab-gym train --config configs/ppo_visits_coarse_v1.yaml --seeds 0,1,2
name: ppo_visits_coarse_rehab_circle_v1
algo: ppo
total_timesteps: 24000       # decisions of 1 s: 400 sessions, about 15 min here
env_id: RehabCircle-v1
n_envs: 2                    # sessions stepped side by side
vec_env: batched             # one process, intervals on threads
seed: 0
train_patients: train        # 64 patients, drawn per episode
eval_patients: validation    # all 8, the same sessions at every evaluation
eval_freq: 4000
eval_sessions_per_patient: 1
checkpoint_freq: 4000
normalize: true
frame_stack: 1
visit_summary:
  cells: [3, 3, 3]
  min_visits: 2              # 2 s in a cell before it can be the best one
env:
  session_s: 60.0
  decision_s: 1.0
hyperparameters:
  n_steps: 120               # per worker: two whole sessions per rollout
  batch_size: 60
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.98                # a horizon of about 50 decisions: most of a session
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
  sde_sample_freq: -1        # one noise draw per rollout: a consistent direction
policy_kwargs:
  net_arch: [64, 64]
  log_std_init: -2.0
