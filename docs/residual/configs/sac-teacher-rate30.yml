# A dated experiment of 2026-12-20 (docs/experiments.md, "A teacher's start"): sac-teacher.yml with
# ent_coef: auto_0.001, the teacher anchor with bc_weight: 1000, a learning rate from 3e-5, and the
# fit's temporal smoothness term, bc_temporal: 100, and a rate penalty of 30 (not 8).
#   astsmc-train --algo sac --config docs/residual/configs/sac-teacher-rate30.yml --seed 0 --threads 1 --out runs/teacher-rate30
#
# SAC residual on Table 1's ASTSMC (kappa = 2 1/deg^2) with the adaptation channel, started
# from a teacher: a --config file over sac.yml (a flat mapping; the keys here replace sac.yml's,
# env_kwargs whole).
#   astsmc-train --algo sac --config train/hyperparams/sac-teacher.yml --seeds 0 1 --out runs/teacher
# The action per joint is (a_i, b_i), as in sac-adaptation.yml: a_i * 10 V added to ASTSMC's
# command, b_i scaling its adaptation gain to 2 * 1e8^min(b_i, 0). Before SAC, the actor is
# cloned from pid-tuned's command as a residual over the ASTSMC at b = -0.5 (kappa = 2e-4)
# on 32 training episodes, then on four DAgger rounds of 32 (astsmc_train.teacher); the actor
# is held for the first 600 000 agent steps while the critic learns its values. It trains on
# the realistic scenario (sensing noise, delay, actuator lag, input-gain mismatch) and is
# validated on realistic-validation. docs/residual-rl.md records what it measured.
n_timesteps: 3600000
learning_rate: lin_0.00003
target_entropy: -6.0
ent_coef: auto_0.001
env_kwargs:
  residual_limit: 10.0
  rate_penalty: 30.0
  decision_period: 5
  error_l1_weight: 0.3
  observer: true
  adaptation_range: 100000000.0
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
bc_temporal: 100.0
