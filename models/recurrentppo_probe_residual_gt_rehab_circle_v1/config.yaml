# RecurrentPPO (an LSTM policy) as the residual about the probe policy's choice, learning
# from the ground truth: configs/ppo_probe_residual_gt_sched_v1.yaml with the LSTM's
# memory in place of the frame stack of 8, and one hidden layer of 64. Playing, the LSTM
# carries the whole session, so the agent can compare every place it has measured, not
# only the last 0.8 s; in training its gradients reach back one rollout (30 s).
#   rehab-gym train --config configs/recurrentppo_probe_residual_gt_v1.yaml --seeds 0,1,2
name: recurrentppo_probe_residual_gt_rehab_circle_v1
algo: recurrentppo
total_timesteps: 40000       # environment decisions (0.1 s each)
env_id: RehabCircle-v1
n_envs: 8                    # 8 sessions side by side (batched: one process)
vec_env: batched
seed: 0
train_patients: train
eval_patients: validation    # all 8, the same 16 sessions at every evaluation
eval_freq: 10000            # an LSTM evaluation costs more: every 10 000 decisions
eval_sessions_per_patient: 2
eval_at_start: true          # the untrained policy plays the probe policy: a candidate too
checkpoint_freq: 10000
normalize: true
frame_stack: 1               # the LSTM is the memory
residual_center: probe
residual_scale: 1.0
reward: ground_truth         # the gap-normalised ground truth, training and selection
env:
  session_s: 60.0
hyperparameters:
  n_steps: 300                # per session: 8 x 300 = 2400 decisions an update
  batch_size: 300
  n_epochs: 5
  learning_rate: lin_2e-4     # from 2e-4 to 0 at the run's end
  target_kl: 0.02
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
  sde_sample_freq: -1          # one noise draw per session and rollout (30 s)
policy_kwargs:
  lstm_hidden_size: 64
  net_arch: [64]
  log_std_init: -2.0
