# A dated experiment of 2026-12-21 (docs/experiments.md, "The whole command's rate"):
# sac-teacher-smooth1000.yml without the residual's rate penalty (rate_penalty: 0, not 8: on the clone
# it was 2.1 times the two error terms together, docs/residual/runs/2026-12-21/reward-terms-clone.txt)
# and the whole command's at 1.0.
#   astsmc-train --algo sac --config docs/residual/configs/sac-teacher-cmd1.yml --seed 0 --threads 1 --out runs/teacher-cmd1
#
n_timesteps: 3600000
learning_rate: lin_0.00003
target_entropy: -6.0
ent_coef: auto_0.001
env_kwargs:
  residual_limit: 10.0
  rate_penalty: 0.0
  decision_period: 5
  error_l1_weight: 0.3
  observer: true
  adaptation_range: 100000000.0
  command_rate_penalty: 1.0
per_joint: true
joint_weights: null
initial_adaptation: -0.5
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
