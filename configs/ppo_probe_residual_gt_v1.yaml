# PPO on RehabCircle-v1 as a residual about the probe policy's choice, learning from the
# ground truth (reward: ground_truth, agents/ground_truth_reward.py): each decision costs
# the patient's effort map at the commanded centre above its least, in units of the
# patient's gap (the fixed circle's effort less the least), plus the env's tracking term;
# the 8 validation sessions that choose the model are scored by their intervals' own
# ground-truth effort in the same units. Known only in simulation: the observation, and so
# what the trained agent acts on, is the same as configs/ppo_probe_residual_v1.yaml's,
# and every other setting is that config's.
#   rehab-gym train --config configs/ppo_probe_residual_gt_v1.yaml --seeds 0,1,2
name: ppo_probe_residual_gt_rehab_circle_v1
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
eval_at_start: true          # the untrained policy plays the probe policy: a candidate too
checkpoint_freq: 20000
normalize: true
frame_stack: 8
residual_center: probe
residual_scale: 1.0
reward: ground_truth         # the gap-normalised ground truth, training and selection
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
  log_std_init: -2.0           # exp(-2.0) x 1 = 0.14 of the region's half-width, about as the residual's
