"""Saving and loading the supervised algorithms: nothing lost, every supervision keyword as in the constructor.

SB3's ``save`` keeps the model's attributes; the supervisor object (rebuilt from its spec, or passed again to
``load``) and the pioneer (saved as torch state, with its optimizer) are kept apart. ``load(path, **kwargs)`` takes
the supervision keywords exactly as the constructor does and refuses what is not a constructor keyword.
"""

import difflib
import inspect
import pathlib
from typing import TYPE_CHECKING, Any

import torch as th
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.type_aliases import GymEnv

from sb3_supervised.common.keywords import SUPERVISION_KEYWORDS
from sb3_supervised.common.retired import refuse_retired_keywords
from sb3_supervised.common.supervisor import supervisor_spec_of

if TYPE_CHECKING:  # what the mixin is mixed into, for the type checker
    from stable_baselines3 import TD3 as _MixedInto
else:
    _MixedInto = object


def constructor_keywords(cls: type) -> set[str]:
    """
    The keywords ``cls(...)`` takes by name: its ``__init__``'s, and, where that ``__init__`` passes
    ``**kwargs`` on (a user's subclass), those of the classes it passes them to, down the MRO.
    """
    names: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" not in klass.__dict__:
            continue
        parameters = inspect.signature(klass.__dict__["__init__"]).parameters.values()
        names |= {p.name for p in parameters if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        if not any(p.kind == p.VAR_KEYWORD for p in parameters):
            break
    return names - {"self", "policy", "env", "_init_setup_model"}


class SavingMixin(_MixedInto):
    """SB3's ``load``, ``set_parameters``, ``load_replay_buffer`` and save lists, with the supervision state kept."""

    pioneer: Any
    pioneer_buffer: Any
    pioneer_buffer_size: int

    if TYPE_CHECKING:

        def supervise(self, raw_obs: Any) -> Any: ...  # ActingMixin's

        def _configure_supervision(self, given: dict[str, Any]) -> None: ...  # SupervisedMixin's

    def _apply_load_overrides(self, overrides: dict[str, Any]) -> None:
        """``load(path, **kwargs)``: each supervision keyword takes effect as it would in the constructor."""
        if "supervisor" in overrides:
            self.supervisor = overrides["supervisor"]
            self.supervisor_spec = supervisor_spec_of(self.supervisor)
        self._configure_supervision(overrides)
        if "k" in overrides:
            self.k = overrides["k"]
        if "pioneer_buffer_size" in overrides or "pioneer_threshold" in overrides:
            self.pioneer_buffer.reconfigure(self.pioneer_buffer_size, overrides.get("pioneer_threshold"))

    @classmethod
    def load(  # type: ignore[override]
        cls,
        path: str | pathlib.Path,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ):
        """
        SB3's ``load``. A supervision keyword given here takes effect exactly as in the constructor
        (``preset`` re-resolves the mechanisms not given explicitly, ``use_pioneer`` adds or drops the
        pioneer, ``pioneer_buffer_size`` resizes ``R_p``, ``k`` sets k); any other keyword must be a
        constructor keyword, else it is refused (SB3 would set it as an attribute and ignore it), a keyword
        retired in issue 46 by name. A model saved before that issue loads where its retired settings are what a kept
        preset runs, else it is refused (:func:`~sb3_supervised.common.retired.check_saved_settings`).
        """
        refuse_retired_keywords(f"{cls.__name__}.load()", kwargs)
        known = constructor_keywords(cls)
        unknown = [name for name in kwargs if name not in known]
        if unknown:
            hints = {name: difflib.get_close_matches(name, sorted(known), n=1) for name in unknown}
            details = ", ".join(
                f"{name!r}" + (f" (did you mean {hint[0]!r}?)" if hint else "") for name, hint in hints.items()
            )
            raise TypeError(f"{cls.__name__}.load() got keywords that are not constructor keywords: {details}")
        overrides = {name: kwargs.pop(name) for name in list(kwargs) if name in SUPERVISION_KEYWORDS}
        if kwargs.get("policy_kwargs") is not None:  # SB3 compares them with the saved ones, which hold what we added
            saved = (load_from_zip_file(path, device="cpu", load_data=True)[0] or {}).get("policy_kwargs") or {}
            added = {name: saved[name] for name in ("n_critics", "ensemble_critic") if name in saved}
            kwargs["policy_kwargs"] = {**added, **kwargs["policy_kwargs"]}
        return super().load(  # type: ignore[misc]
            path, env, device, custom_objects, print_system_info, force_reset, _supervision_overrides=overrides, **kwargs
        )

    def set_parameters(self, load_path_or_dict: Any, exact_match: bool = True, device: th.device | str = "auto") -> None:
        """
        SB3's (a zip or a dict of state dicts), with the pioneer matched to this model: dropped when it has none,
        and started as the loaded actor when the source has none (a plain SB3 zip, or a model without a pioneer).
        """
        if isinstance(load_path_or_dict, dict):
            params = dict(load_path_or_dict)
        else:
            _, params, _ = load_from_zip_file(load_path_or_dict, device=device, load_data=False)
        if self.pioneer is None:
            params = {name: value for name, value in params.items() if not name.startswith("pioneer")}
        elif "pioneer" not in params and "policy" in params:
            params["pioneer"] = {name[6:]: value for name, value in params["policy"].items() if name.startswith("actor.")}
            params["pioneer.optimizer"] = self.pioneer.optimizer.state_dict()  # a fresh one
        super().set_parameters(params, exact_match=exact_match, device=device)  # type: ignore[misc]

    def load_replay_buffer(self, path: Any, truncate_last_traj: bool = True) -> None:
        """SB3's, with the model's supervisor attached again to the loaded buffer."""
        super().load_replay_buffer(path, truncate_last_traj)  # type: ignore[misc]
        self.replay_buffer.supervise = self.supervise  # type: ignore[union-attr]

    def _excluded_save_params(self) -> list[str]:
        live = ["supervisor", "pioneer", "_supervisor_cache", "last_supervision_step"]  # objects, or saved as torch state
        return [*super()._excluded_save_params(), *live]  # type: ignore[misc]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, torch_variables = super()._get_torch_save_params()  # type: ignore[misc]
        if self.pioneer is not None:
            state_dicts = [*state_dicts, "pioneer", "pioneer.optimizer"]
        return state_dicts, torch_variables
