# PPO on RehabCircle-v1 with an explicit history: the MLP policy sees the last 8
# observations (0.8 s: more than one lap of the circle at omega = 10 rad/s) side by side,
# so it can compare what it measured at the centres it has just visited. Exploration is
# gSDE's (state-dependent noise drawn once per rollout): white noise on the target
# centre, every 0.1 s through the centre's rate limit, only jitters the circle in place
# (a first run with it was flat over 60 000 decisions).
#   rehab-gym train --config configs/ppo_stack_v1.yaml --seeds 0,1,2
name: ppo_stack_rehab_circle_v1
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
frame_stack: 8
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
