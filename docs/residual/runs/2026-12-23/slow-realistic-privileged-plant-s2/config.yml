batch_size: 256
best_within_budget: true
buffer_size: 1000000
checkpoint_freq: 1500000
ent_coef: auto
env_kwargs:
  base_kappa: 0.000609
  decision_period: 5
  error_l1_weight: 0.3
  rate_penalty: 8.0
  residual_limit: 10.0
eval_episodes: 16
eval_freq: 375000
eval_suite: realistic-validation
gamma: 0.9975
gradient_steps: 1
initial_std: 0.1
joint_weights:
- 0.65
- 0.87
- 1.48
learning_rate: lin_0.0003
learning_starts: 5000
n_envs: 32
n_timesteps: 3600000
per_joint: true
policy: MlpPolicy
policy_kwargs:
  net_arch:
  - 128
  - 128
privileged_critic: true
privileged_entries:
- a
- b
- rho
- friction
scenario: realistic
target_entropy: -3.0
tau: 0.005
train_freq: 1
warmup_std: 0.1
