batch_size: 256
buffer_size: 1000000
checkpoint_freq: 1500000
ent_coef: auto
env_kwargs:
  base: false
  rate_penalty: 4.0
  residual_limit: null
eval_episodes: 16
eval_freq: 750000
gamma: 0.995
gradient_steps: 1
initial_std: 0.1
learning_rate: 0.0003
learning_starts: 5000
n_envs: 16
n_timesteps: 7500000
per_joint: true
policy: MlpPolicy
policy_kwargs:
  net_arch:
  - 128
  - 128
tau: 0.005
train_freq: 1
warmup_std: 0.1
