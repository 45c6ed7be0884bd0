# SupervisedDDPG (sb3_supervised) in RL Baselines3 Zoo format:
#   python -m sb3_supervised.zoo train --algo supervised_ddpg --env LunarLanderContinuous-v3
# (this file is the default -conf of the supervised algorithms; supervised_td3 reads it too).
#
# DDPG settings are the zoo's hyperparams/ddpg.yml (td3.yml for the MuJoCo block, whose v4
# entries are used for v5). The supervisor is a spec string (a yml cannot hold a callable):
# "builtin:<name>", a path to a saved SB3 zip, or "zoo:<rl_zoo3 run folder>". The supervision
# schedule is flat keyword arguments of SupervisedDDPG (README: "Schedule and pioneer keywords").
# The zoo's learning_starts is kept: during the warm-up the combined policy acts (random
# actions only at k = 0), it only delays the gradient updates.

# Tiny and fast (a few seconds): for tests and smoke runs, not for results
Pendulum-v1:
  n_timesteps: 400
  policy: 'MlpPolicy'
  gamma: 0.98
  buffer_size: 10000
  learning_starts: 100
  batch_size: 64
  noise_type: 'normal'
  noise_std: 0.1
  gradient_steps: 1
  train_freq: 1
  learning_rate: !!float 1e-3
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
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  gamma: 0.98
  buffer_size: 200000
  learning_starts: 1000        # not the zoo's 10000: k decays during the warm-up (10 steps of it in 40 episodes)
  noise_type: 'normal'
  noise_std: 0.1
  gradient_steps: 1
  train_freq: 1
  learning_rate: !!float 1e-3
  policy_kwargs: "dict(net_arch=[400, 300])"
  supervisor: "builtin:lunar_lander"
  failure: negative_return     # the paper's crash: an episode with a negative return
  preset: adaptive             # the default (README, "The default"); "paper" reproduces the paper exactly
  k: 1.0
  k_decay: 0.06
  k_decay_every: 2             # the default's; the paper lowers k every 4 episodes
  pioneer_gradient_steps: 50
  pioneer_batch_size: 256
  pioneer_buffer_size: 50000

# === MuJoCo (the zoo's HalfCheetah-v4 defaults) ===
HalfCheetah-v5: &mujoco-defaults
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  learning_starts: 10000
  noise_type: 'normal'
  noise_std: 0.1
  train_freq: 1
  gradient_steps: 1
  learning_rate: !!float 1e-3
  batch_size: 256
  policy_kwargs: "dict(net_arch=[400, 300])"
  supervisor: "builtin:half_cheetah_weak"   # a weak gait: hand over fast
  failure: terminated
  preset: adaptive
  k: 1.0
  k_decay: 0.04
  k_decay_every: 2
  pioneer_gradient_steps: 50
  pioneer_batch_size: 256
  pioneer_buffer_size: 50000

InvertedPendulum-v5:
  <<: *mujoco-defaults
  n_timesteps: !!float 1e5
  supervisor: "builtin:inverted_pendulum"
  failure: terminated          # the pole fell
  k_decay: 0.1
  k_decay_every: 2             # episodes are up to 1000 steps: few of them in 1e5 steps

Reacher-v5:
  <<: *mujoco-defaults
  n_timesteps: !!float 3e5
  supervisor: "builtin:reacher"
  failure: terminated          # Reacher only truncates (50 steps): no crash
  k_decay: 0.03
  k_decay_every: 20            # 50-step episodes: thousands of them

# A robot arm (panda-gym, `pip install -e ".[panda]"`; the zoo needs `--gym-packages panda_gym`):
# goal-conditioned Dict observations with HER, as the zoo's TD3 PandaPush entry, on smaller nets.
# A failure is the cube leaving the table (CubeOffTable reports it as info["cost"]).
PandaPush-v3: &panda-push
  n_timesteps: !!float 1e5
  policy: 'MultiInputPolicy'
  env_wrapper:                 # repeatable episodes after the seeded first reset (panda-gym #94), then the cost
    - sb3_supervised.experiments.envs.SeededResets
    - sb3_supervised.experiments.envs.CubeOffTable
  gamma: 0.95
  buffer_size: 200000
  # not the zoo's 1000: at k_decay 0.06, k fell to 0.21-0.33 in the ~45 episodes of a 1000-step warm-up and the learner
  # took its first states untrained (the push's worst window was in episodes 1-100 on every seed); HER needs more than
  # the 50-step episode
  learning_starts: 100
  batch_size: 256
  noise_type: 'normal'
  noise_std: 0.1
  learning_rate: !!float 1e-3
  replay_buffer_class: HerReplayBuffer
  # imitation_her_ratio=0: the cloning batches keep each episode's own goal (the critic's stay relabelled), and the
  # learner's observations standardised (the push's stay raw): the push's clone alone succeeded 87 % so against 76 %
  # (docs/results/bench/clone_check.md, 3 seeds)
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4, imitation_her_ratio=0.0)"
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  # a deeper actor than critics: a 128x128 actor's clone of the push succeeds 48-66 %, a 256x256x256 one's 62-90 %
  # (docs/results/bench/clone_check.md); the 5 critics keep the cheaper net
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256, 256], qf=[128, 128]))"
  supervisor: "builtin:panda_push"
  failure: cost
  # one action per state, base margin 2, the push alone while the learner's episodes go worse, imitation weight 100,
  # 2 gradient steps per env step (on TD3 with policy_delay 1: add `-params policy_delay:1` to supervised_td3; DDPG
  # updates its actor at every step already), 4 cloning steps of the actor alone per gradient step, and the choice paced
  # by a slower k (a surely-better state is the learner's with chance 1 - k max(trust, k); k is 0.6 at episode 50).
  # Seeds 0-2 (docs/results/panda/handover.md, the row
  # arm_recipe): 90, 90, 89 % training success, worst
  # 50-episode windows 84, 84, 76 %, 2, 2, 2 cubes off the table in 600 episodes, the learner alone 84, 88, 76 % of 50.
  # Raw observations on relabelled goals (the entry before, seeds 0-2): 90, 89, 89 %; 86, 82, 80 %; 4, 3, 2; 72, 64, 64 %
  # (seeds 3-5: 89, 90, 88; 84, 80, 78; 4, 2, 3; 76, 44, 76). Unpaced (the entry before that): 89, 89, 88 %;
  # 78, 82, 70 %; 4, 2, 5; 74, 74, 64 %: unpaced, k moves almost nothing, and the learner takes every surely-better
  # state from its first gradient steps.
  # The 2 gradient steps cost about 2x per env step, the cloning steps take the hold from 1.92x TD3 + HER's time to
  # 3.58x (a quiet machine, docs/results/bench/bench_her_quiet.md)
  preset: choice
  release_margin: 2.0
  check_learner: .inf
  imitation_coef: 100.0
  gradient_steps: 2
  imitation_steps: 4
  pace_choice: true
  k: 1.0
  k_decay: 0.02
  k_decay_every: 2

# The second arm task (panda-gym's PandaPickAndPlace-v3, the gripper free): the push's settings with the scripted pick,
# and every 10th episode the learner's alone (the pick's actions stored for the imitation term at the states it
# reaches: DAgger). Seeds 0-2 (docs/results/panda_pick/handover.md, the row
# arm_paced_learner10): 98, 97, 98 % training success, worst 50-episode
# windows 92, 90, 94 %, 1, 2, 1 cubes off the table in 600 episodes (the pick alone: 0), the learner alone 98, 92, 98 %
# of 50. The push's settings alone (the row without _learner10): 99, 99, 98 %; 96, 96, 94 %; 1, 1, 3; 92, 90, 34 %.
# On the push the learner's episodes cost windows and cubes for no clear gain (results.md), so its entry has none.
# These ran before the push took standardised observations and cloning on own goals: the pick keeps raw ones, relabelled.
PandaPickAndPlace-v3:
  <<: *panda-push
  supervisor: "builtin:panda_pick_and_place"
  learner_alone_every: 10
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  normalize: false
