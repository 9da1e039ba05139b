# As configs/ppo_probe_residual_gt_v1.yaml (the residual about the probe's choice, learning
# from the ground truth), with a third of its learning rate and an evaluation every
# 10 000 decisions: two of that config's three runs improve on the probe policy by
# validation in their first 20 000 to 40 000 decisions and then fall (the third only falls).
#   rehab-gym train --config configs/ppo_probe_residual_gt_slow_v1.yaml --seeds 0,1,2
name: ppo_probe_residual_gt_slow_rehab_circle_v1
algo: ppo
total_timesteps: 120000      # environment decisions (0.1 s each)
env_id: RehabCircle-v1
n_envs: 8                    # 8 sessions side by side (batched: one process)
vec_env: batched
seed: 0
train_patients: train
eval_patients: validation    # all 8, the same sessions at every evaluation
eval_freq: 10000            # every 10 000 decisions: the peak comes early
eval_sessions_per_patient: 1
eval_at_start: true          # the untrained policy plays the probe policy: a candidate too
checkpoint_freq: 10000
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
  learning_rate: 0.00003      # a third of ppo_probe_residual_gt_v1.yaml's, whose runs peak
                              # by 40 000 decisions (or at the start) and then fall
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
