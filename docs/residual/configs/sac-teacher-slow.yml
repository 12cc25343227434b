# A dated experiment of 2026-12-21 (docs/experiments.md, "A capped adaptation channel, and the
# slowed base trained on realistic"): the teacher's clone of pid-tuned on residual-sac's base
# (ASTSMC with kappa = 6.09e-4 1/deg^2, no adaptation channel) instead of Table 1's with the
# channel, with the warm start of sac-teacher-smooth1000.yml (32 episodes, four DAgger rounds,
# the temporal term at 100) and the observer's entries. Run for the clone alone:
#   python -m astsmc_train.clone --config docs/residual/configs/sac-teacher-slow.yml --save runs/clone-slow/model.zip
#
n_timesteps: 3600000
learning_rate: lin_0.00003
ent_coef: auto_0.001
env_kwargs:
  residual_limit: 10.0
  rate_penalty: 8.0
  base_kappa: 0.000609
  decision_period: 5
  error_l1_weight: 0.3
  observer: true
per_joint: true
joint_weights: null
scenario: realistic
eval_suite: realistic-validation
eval_freq: 375000
teacher: pid-tuned
teacher_episodes: 32
bc_epochs: 20
dagger_rounds: 4
actor_delay: 600000
bc_weight: 1000.0
anchor_smoothness: true
bc_temporal: 100.0
best_within_budget: true
