"""Training of learned (residual) policies with stable-baselines3 (import name ``astsmc_train``)."""
