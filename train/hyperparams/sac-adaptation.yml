# SAC residual on Table 1's ASTSMC (kappa = 2 1/deg^2) with the adaptation channel: a --config
# file over sac.yml (a flat mapping; the keys here replace sac.yml's, env_kwargs whole).
#   astsmc-train --algo sac --config train/hyperparams/sac-adaptation.yml --seed 0 --out runs/adaptation
# The action per joint is (a_i, b_i): a_i * 10 V added to ASTSMC's command, b_i scales its
# adaptation gain to 2 * 1e8^min(b_i, 0) for the decision (a zero action is Table 1's ASTSMC
# bit for bit). The agent starts at b_i = -0.5 (kappa = 2e-4: the adaptation that leaves a
# voltage residual room, astsmc-analysis residual-probe --suite realistic-validation) and may
# move it. It trains on the realistic scenario (sensing noise, delay, actuator lag, input-gain
# mismatch) with the observer's entries (error integral, disturbance estimate) and is
# validated on realistic-validation. docs/residual-rl.md records what it measured.
n_timesteps: 3600000
target_entropy: -6.0
env_kwargs:
  residual_limit: 10.0
  rate_penalty: 8.0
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
