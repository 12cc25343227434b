"""Training of learned (residual) policies with stable-baselines3."""
