# SupervisedSAC (sb3_supervised) in RL Baselines3 Zoo format:
#   python -m sb3_supervised.zoo train --algo supervised_sac --env LunarLanderContinuous-v3
# (this file is the default -conf of supervised_sac).
#
# SAC settings are the zoo's hyperparams/sac.yml (no action noise: SAC explores by sampling; the
# MuJoCo block's v4 entries are used for v5). The supervisor and the supervision schedule are those
# of supervised_ddpg.yml, whose header explains them.

# Tiny and fast (a few seconds): for tests and smoke runs, not for results
Pendulum-v1:
  n_timesteps: 400
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 10000
  learning_starts: 100
  batch_size: 64
  policy_kwargs: "dict(net_arch=[16, 16])"
  supervisor: "builtin:pendulum"
  failure: terminated          # Pendulum never terminates: no crash can happen
  k: 1.0
  k_decay: 0.5
  k_decay_every: 1
  pioneer_gradient_steps: 10
  pioneer_batch_size: 64
  pioneer_buffer_size: 10000

LunarLanderContinuous-v3:
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  batch_size: 256
  learning_rate: lin_7.3e-4
  buffer_size: 1000000
  ent_coef: 'auto'
  gamma: 0.99
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  learning_starts: 1000        # not the zoo's 10000: k decays during the warm-up
  policy_kwargs: "dict(net_arch=[400, 300])"
  supervisor: "builtin:lunar_lander"
  failure: negative_return     # the paper's crash: an episode with a negative return
  k: 1.0
  k_decay: 0.06
  k_decay_every: 4

# === MuJoCo (the zoo's HalfCheetah-v4 defaults) ===
HalfCheetah-v5: &mujoco-defaults
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_starts: 10000
  supervisor: "builtin:half_cheetah_weak"   # a weak gait: hand over fast
  failure: terminated
  k: 1.0
  k_decay: 0.04
  k_decay_every: 4

InvertedPendulum-v5:
  <<: *mujoco-defaults
  n_timesteps: !!float 1e5
  supervisor: "builtin:inverted_pendulum"
  failure: terminated          # the pole fell
  k_decay: 0.1
  k_decay_every: 2

Reacher-v5:
  <<: *mujoco-defaults
  n_timesteps: !!float 3e5
  supervisor: "builtin:reacher"
  failure: terminated          # Reacher only truncates (50 steps): no crash
  k_decay: 0.03
  k_decay_every: 20

# A robot arm (panda-gym; the zoo needs `--gym-packages panda_gym`): the default's settings, not supervised_ddpg.yml's
# choice (measured on TD3 only: on SAC no arm run has been made)
PandaPush-v3: &panda-push
  n_timesteps: !!float 1e5
  policy: 'MultiInputPolicy'
  env_wrapper:                 # repeatable episodes after the seeded first reset (panda-gym #94), then the cost
    - sb3_supervised.experiments.envs.SeededResets
    - sb3_supervised.experiments.envs.CubeOffTable
  gamma: 0.95
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  learning_rate: !!float 1e-3
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  policy_kwargs: "dict(net_arch=[128, 128])"
  supervisor: "builtin:panda_push"
  failure: cost
  k: 1.0
  k_decay: 0.06
  k_decay_every: 8

# The second arm task, the same settings with the scripted pick
PandaPickAndPlace-v3:
  <<: *panda-push
  supervisor: "builtin:panda_pick_and_place"
