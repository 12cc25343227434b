# Search space of `astsmc-tune residual`: the residual agent's training settings (one number
# each, for all joints), around train/hyperparams/sac.yml's values, which are the first trial
# (learning_rate lin_3e-4, residual_limit 10 V, rate_penalty 8, decision_period 5, error_l1_weight 0.3).
method: residual
params:
  learning_rate:     # SAC's initial learning rate, decayed linearly to 0 over the budget
    low: 3.0e-5
    high: 3.0e-3
    log: true
  residual_limit:    # [V] the residual's full scale (ASTSMC's command plus it is saturated at 10 V)
    low: 1.0
    high: 20.0
    log: true
  rate_penalty:      # weight of |r_k - r_(k-1)| / residual_limit in the reward
    low: 0.1
    high: 100.0
    log: true
  decision_period:   # [periods of dt = 1 ms] control periods per agent decision
    choices: [1, 2, 5, 10, 20]
  error_l1_weight:   # weight of the reward's L1 error term
    low: 0.01
    high: 3.0
    log: true
