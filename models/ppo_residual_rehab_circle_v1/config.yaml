# PPO on RehabCircle-v1 as a residual policy about the population centre: the action is
# an offset from the train population's least-effort centre (rehab_gym/data/population.json,
# computed from the train patients only), so the untrained policy already plays the
# PopulationCircle baseline and learns only this patient's correction to it. Otherwise
# as configs/ppo_stack_v1.yaml (frame stack of 8, gSDE), with the noise halved in action
# units because an action of 1 moves twice as far (residual_scale 2: the whole region
# stays reachable from the reference).
# Updates are smaller than the stack's: 8 sessions of 8 patients per update (n_envs 8,
# as fast here as 2: batched), a third of its learning rate, 5 epochs and a KL stop. With
# the stack's own (2 sessions, 3e-4, 10 epochs) a first seed fell from the population
# centre's validation return, -575.2, to -580.3 at 20 000 decisions and -606.8 at 40 000.
#   rehab-gym train --config configs/ppo_residual_v1.yaml --seeds 0,1,2
name: ppo_residual_rehab_circle_v1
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
frame_stack: 8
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
