# As configs/ppo_probe_residual_gt_v1.yaml (the residual about the probe's choice, learning
# from the ground truth), trained only as long as that config's runs improved: 40 000
# decisions (40 800: 17 whole updates, the last at rate 0), the learning rate falling
# linearly from 2e-4 to 0 over them (about the summed step of 40 000 decisions at that
# config's constant 1e-4), evaluated every 5 000 on two sessions of each validation
# patient (16), so that the model kept is told apart by more than one session a patient.
#   rehab-gym train --config configs/ppo_probe_residual_gt_sched_v1.yaml --seeds 0,1,2
name: ppo_probe_residual_gt_sched_rehab_circle_v1
algo: ppo
total_timesteps: 40000       # environment decisions (0.1 s each)
env_id: RehabCircle-v1
n_envs: 8                    # 8 sessions side by side (batched: one process)
vec_env: batched
seed: 0
train_patients: train
eval_patients: validation    # all 8, the same 16 sessions at every evaluation
eval_freq: 5000
eval_sessions_per_patient: 2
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
  learning_rate: lin_2e-4     # RL Zoo's form: from 2e-4 to 0 at the run's end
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
