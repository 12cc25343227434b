# the best trial (10 of 64) of: astsmc-tune residual --schedule batch --out runs/tune/residual
# objective 0.931741 (relative); train it with
#   astsmc-train --algo sac --config runs/tune/residual/best.yml --seed 0 --out runs/residual-tuned
env_kwargs:
  base_kappa: null
  decision_period: 20
  error_l1_weight: 0.08682559409377605
  rate_penalty: 0.11542675973617442
  residual_limit: 3.0173999174863475
learning_rate: lin_3.2945052045607336e-05
