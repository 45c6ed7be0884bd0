"""The supervision keywords are written once: both signatures, the docstrings and the presets follow the table."""

import inspect

import pytest
from stable_baselines3 import DDPG, SAC, TD3

from sb3_supervised import SupervisedDDPG, SupervisedSAC, SupervisedTD3
from sb3_supervised.common.keywords import SUPERVISION_KEYWORDS
from sb3_supervised.common.presets import MECHANISMS, PRESETS, SETTINGS
from sb3_supervised.common.retired import RETIRED_KEYWORDS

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
        assert set(preset) == set(MECHANISMS) | set(SETTINGS)
    for name in MECHANISMS:
        assert SUPERVISION_KEYWORDS[name].default is None  # None: the preset's value
    for name in SETTINGS:  # a preset's setting: an attribute, no keyword
        assert hasattr(model, name) and name not in SUPERVISION_KEYWORDS, name


def test_the_22_kept_keywords_and_the_3_presets_of_issue_46():
    kept = (
        "supervisor failure preset k k_decay k_decay_every k_target_return k_target_window imitation_coef use_pioneer "
        "pioneer_gradient_steps pioneer_batch_size pioneer_learning_rate pioneer_buffer_size pioneer_threshold "
        "ensemble_size supervisor_checks release_margin check_learner imitation_steps pace_choice learner_alone_every"
    ).split()
    assert list(SUPERVISION_KEYWORDS) == kept and len(kept) == 22
    assert list(PRESETS) == ["paper", "adaptive", "choice"]
    assert len(RETIRED_KEYWORDS) == 22 and not set(RETIRED_KEYWORDS) & set(SUPERVISION_KEYWORDS)
    assert all(keyword.doc.strip() for keyword in SUPERVISION_KEYWORDS.values())


@pytest.mark.parametrize("algo", [SupervisedDDPG, SupervisedTD3, SupervisedSAC])
@pytest.mark.parametrize(
    "name, value", [("q_filter", True), ("fallback_threshold", 0.3), ("arbitration", True), ("k_min", 0.0)]
)
def test_a_retired_keyword_is_a_type_error_that_names_it(algo, name, value):
    """SB3 users expect a TypeError for an unknown keyword; this one also says it was retired and where to read why."""
    with pytest.raises(TypeError, match=rf"{algo.__name__}\(\) got keywords retired in issue 46 .*docs/presets.md.*'{name}'"):
        algo("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, **{name: value})
    with pytest.raises(TypeError, match="unexpected keyword argument 'no_such_keyword'"):  # Python's own for the others
        algo("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, no_such_keyword=1)


@pytest.mark.parametrize("preset", ["safe", "arbitrated"])
def test_a_retired_preset_is_refused_with_what_to_use_instead(preset):
    with pytest.raises(
        ValueError, match=rf"preset '{preset}' was retired in issue 46 \(last in commit 5459ed1.*preset='adaptive'"
    ):
        SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, preset=preset)


def test_the_callers_policy_kwargs_are_not_written_into():
    """SB3 writes use_sde (SAC) and n_critics (DDPG) into the dict it is given: a TD3 built from it later would break."""
    policy_kwargs = dict(net_arch=[8])
    for algo in (SupervisedSAC, SupervisedDDPG, SupervisedTD3):
        algo("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, policy_kwargs=policy_kwargs, ensemble_size=3)
    assert policy_kwargs == {"net_arch": [8]}


def test_an_explicit_ensemble_keyword_is_kept_at_k_0():
    """
    At k = 0 a model is plain SB3 (TD3's 2 critics) unless the ensemble is asked for: ``ensemble_size`` given keeps it,
    with the preset's settings, never dropped silently.
    """

    def make(**kwargs):
        return SupervisedTD3("MlpPolicy", FixedLengthEnv(), supervisor=half_supervisor, k=0.0, **kwargs)

    plain = make()
    assert (plain.ensemble_size, plain.target_subset, plain.arbitration, plain.critic.n_critics) == (None, None, False, 2)
    asked = make(ensemble_size=3)
    assert (asked.ensemble_size, asked.target_subset, asked.arbitration, asked.critic.n_critics) == (3, 2, True, 3)
