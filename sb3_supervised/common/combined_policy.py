"""The combined controller ``k mu_s + (1 - k) mu_a`` as an object ``evaluate_policy`` accepts."""

from typing import Any

import numpy as np

from sb3_supervised.common.observations import is_single, take


class CombinedPolicy:
    """
    What actually acts during training, without exploration noise: ``model.predict`` is the
    learner alone, this is the blend (per state under the arbitration), computed by the same ``model.combine`` as the
    executed action.

    :param model: a SupervisedDDPG / SupervisedTD3
    :param k: combination factor to evaluate at (default: the model's current ``k``)

    ``predict(deterministic=True)`` is the learner's mean action in the blend and, under ``pace_choice``, hands a
    surely better state to the learner where its chance in training is at least ½, with no draw;
    ``deterministic=False`` draws who acts as training does.
    """

    def __init__(self, model: Any, k: float | None = None):
        self.model = model
        self.k = k
        if model.supervisor is None and (model.k if k is None else k) > 0:
            raise ValueError(
                f"CombinedPolicy needs the model's supervisor to blend at k = {model.k if k is None else k}: "
                "it was an object, "
                f"which is not saved; pass it again, e.g. {type(model).__name__}.load(path, supervisor=...)"
            )

    def predict(
        self,
        observation: np.ndarray,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        model = self.model
        k = model.k if self.k is None else self.k
        obs = (
            {key: np.asarray(value) for key, value in observation.items()}
            if isinstance(observation, dict)
            else np.asarray(observation)
        )
        single = is_single(obs, model.observation_space)
        batch = take(obs, None) if single else obs  # a leading batch axis
        vec_normalize = model._vec_normalize_env
        raw = vec_normalize.unnormalize_obs(batch) if vec_normalize is not None else batch
        learner, _ = model.predict(batch, deterministic=True)
        supervisor_action = model.supervise(raw)
        learner_action = model.policy.scale_action(learner)
        combined = model.combine(batch, supervisor_action, learner_action, k=k, deterministic=deterministic)[0]
        action = model.policy.unscale_action(combined)
        return (action[0] if single else action), state
