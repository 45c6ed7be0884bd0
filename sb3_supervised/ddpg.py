"""SupervisedDDPG: SupervisedTD3 with DDPG's settings, as SB3's DDPG is TD3 with them."""

from typing import Any

import torch as th
from stable_baselines3 import DDPG
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.td3.policies import TD3Policy

from sb3_supervised.common.keywords import document_supervision
from sb3_supervised.common.safety import FailureFn
from sb3_supervised.common.supervisor import SupervisorSpec
from sb3_supervised.td3 import SupervisedTD3


@document_supervision
class SupervisedDDPG(SupervisedTD3, DDPG):
    """
    Supervised DDPG with a pioneer network (the paper's algorithm).

    Towards Physically Safe Reinforcement Learning under Supervision (Zhang, Balkcom, Li).
    The executed action is ``clip(k mu_s(s) + (1 - k) mu_a(s) + noise)`` in the policy's scaled
    space; the actor is trained through that blend plus ``lambda/2 ||mu_a - mu_s||^2``; ``k``
    decays over episodes, and a pioneer pre-fitted for the next ``k`` replaces the learner at
    each decay. It is :class:`~sb3_supervised.SupervisedTD3` without TD3's tricks (one critic, no
    policy delay, no target smoothing), and an SB3 ``DDPG``: with
    ``k=0, imitation_coef=0, use_pioneer=False`` it is exactly SB3's DDPG.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, ...)
    :param env: The environment to learn from (if registered in Gym, can be str)
    :param learning_rate: learning rate for adam optimizer (actor, critic and pioneer)
    :param buffer_size: size of the replay buffer
    :param learning_starts: how many steps of the model to collect transitions for before learning starts
        (the combined policy acts during them; uniform random actions only when ``k = 0``)
    :param batch_size: Minibatch size for each gradient update
    :param tau: the soft update coefficient ("Polyak update", between 0 and 1)
    :param gamma: the discount factor
    :param train_freq: Update the model every ``train_freq`` steps, or a tuple like ``(5, "step")``
    :param gradient_steps: How many gradient steps to do after each rollout (-1: as many as env steps)
    :param action_noise: the action noise added to the combined action
    :param replay_buffer_class: None, or ``HerReplayBuffer`` (the supervised buffers are chosen by the model)
    :param replay_buffer_kwargs: Keyword arguments to pass to the replay buffer on creation.
    :param optimize_memory_usage: Enable a memory efficient variant of the replay buffer
    :param n_steps: n-step returns (the bootstrap blends at the n-th next state)
    {supervision_params}
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation
    :param verbose: Verbosity level: 0 for no output, 1 for info messages, 2 for debug messages
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run.
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    def __init__(
        self,
        policy: str | type[TD3Policy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-3,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        supervisor: SupervisorSpec | None = None,
        failure: str | FailureFn = "auto",
        preset: str = "adaptive",
        k: float = 1.0,
        k_decay: float = 0.06,
        k_decay_every: int | None = None,
        k_target_return: float | None = None,
        k_target_window: int = 10,
        imitation_coef: float | str | None = None,
        use_pioneer: bool = True,
        pioneer_gradient_steps: int = 50,
        pioneer_batch_size: int = 256,
        pioneer_learning_rate: float | None = None,
        pioneer_buffer_size: int = 50_000,
        pioneer_threshold: float | None = None,
        ensemble_size: int | None = None,
        supervisor_checks: int | None = None,
        release_margin: float | None = None,
        check_learner: bool | float | None = None,
        imitation_steps: int = 0,
        pace_choice: bool | str | None = None,
        learner_alone_every: int = 0,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        super().__init__(
            policy=policy,
            env=env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            supervisor=supervisor,
            failure=failure,
            preset=preset,
            k=k,
            k_decay=k_decay,
            k_decay_every=k_decay_every,
            k_target_return=k_target_return,
            k_target_window=k_target_window,
            imitation_coef=imitation_coef,
            use_pioneer=use_pioneer,
            pioneer_gradient_steps=pioneer_gradient_steps,
            pioneer_batch_size=pioneer_batch_size,
            pioneer_learning_rate=pioneer_learning_rate,
            pioneer_buffer_size=pioneer_buffer_size,
            pioneer_threshold=pioneer_threshold,
            ensemble_size=ensemble_size,
            supervisor_checks=supervisor_checks,
            release_margin=release_margin,
            check_learner=check_learner,
            imitation_steps=imitation_steps,
            pace_choice=pace_choice,
            learner_alone_every=learner_alone_every,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            # DDPG's settings, as SB3's DDPG passes them to TD3 (a target noise > 0 that the clip of 0 cancels)
            policy_delay=1,
            target_noise_clip=0.0,
            target_policy_noise=0.1,
            _init_setup_model=False,
        )
        if "n_critics" not in self.policy_kwargs:  # one critic (in a copy: SB3's DDPG writes into the caller's dict)
            self.policy_kwargs = {**self.policy_kwargs, "n_critics": 1}
        if _init_setup_model:
            self._setup_model()
