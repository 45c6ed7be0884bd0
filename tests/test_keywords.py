"""The supervision keywords are written once: both signatures, the docstrings and the presets follow the table."""

import inspect

import pytest
from stable_baselines3 import DDPG, SAC, TD3

from sb3_supervised import SupervisedDDPG, SupervisedSAC, SupervisedTD3
from sb3_supervised.common.keywords import SUPERVISION_KEYWORDS
from sb3_supervised.common.presets import MECHANISMS, PRESETS

from .helpers import TINY, FixedLengthEnv, half_supervisor


@pytest.mark.parametrize("ours, theirs", [(SupervisedDDPG, DDPG), (SupervisedTD3, TD3), (SupervisedSAC, SAC)])
def test_signature_is_sb3s_plus_the_table(ours, theirs):
    ours_params = inspect.signature(ours.__init__).parameters
    theirs_params = inspect.signature(theirs.__init__).parameters
    # SB3's keywords, in SB3's order and with SB3's defaults ...
    sb3_names = [name for name in ours_params if name not in SUPERVISION_KEYWORDS]
    assert sb3_names == list(theirs_params)
    for name in sb3_names:
        assert ours_params[name].default == theirs_params[name].default, name
    # ... and the supervision keywords, in the table's order, with its defaults, documented with its text
    supervision = [name for name in ours_params if name in SUPERVISION_KEYWORDS]
    assert supervision == list(SUPERVISION_KEYWORDS)
    docstring = " ".join(ours.__doc__.split())
    for name, keyword in SUPERVISION_KEYWORDS.items():
        assert ours_params[name].default == keyword.default, name
        assert f":param {name}: {' '.join(keyword.doc.split())}" in docstring, name
    assert issubclass(ours, theirs)


def test_every_keyword_is_an_attribute_of_the_same_name():
    model = SupervisedDDPG("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, **TINY)
    for name in SUPERVISION_KEYWORDS:
        assert hasattr(model, name), name
    assert set(MECHANISMS) <= set(SUPERVISION_KEYWORDS)
    for preset in PRESETS.values():
        assert set(preset) == set(MECHANISMS)
    for name in MECHANISMS:
        assert SUPERVISION_KEYWORDS[name].default is None  # None: the preset's value


def test_the_callers_policy_kwargs_are_not_written_into():
    """SB3 writes use_sde (SAC) and n_critics (DDPG) into the dict it is given: a TD3 built from it later would break."""
    policy_kwargs = dict(net_arch=[8])
    for algo in (SupervisedSAC, SupervisedDDPG, SupervisedTD3):
        algo("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, policy_kwargs=policy_kwargs, ensemble_size=3)
    assert policy_kwargs == {"net_arch": [8]}


def test_an_explicit_ensemble_keyword_is_kept_at_k_0():
    """
    At k = 0 a model is plain SB3 (TD3's 2 critics) unless the ensemble is asked for: ``target_subset`` or
    ``arbitration=True`` given keep it as the preset gives it (5 critics), never dropped silently.
    """

    def make(**kwargs):
        return SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k=0.0, **kwargs)

    plain = make()
    assert (plain.ensemble_size, plain.target_subset, plain.arbitration, plain.critic.n_critics) == (None, None, False, 2)
    subset = make(target_subset=3)
    assert (subset.ensemble_size, subset.target_subset, subset.critic.n_critics) == (5, 3, 5)
    arbitrated = make(arbitration=True)
    assert (arbitrated.arbitration, arbitrated.target_subset, arbitrated.critic.n_critics) == (True, 2, 5)
    off = make(arbitration=False)
    assert (off.arbitration, off.target_subset, off.critic.n_critics) == (False, None, 2)
