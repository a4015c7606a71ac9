"""``analysis.fanova.FanovaEvaluator`` gives Optuna's own fANOVA importances, to rounding."""

import numpy as np
import optuna
import pytest
from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution
from optuna.importance import FanovaImportanceEvaluator, get_param_importances

from analysis.fanova import FanovaEvaluator
from analysis.importance import _search_distributions


def _study(distributions, n, value, seed=0):
    rng = np.random.default_rng(seed)
    study = optuna.create_study(direction="maximize", storage=optuna.storages.InMemoryStorage())
    for _ in range(n):
        params = {}
        for name, d in distributions.items():
            if isinstance(d, CategoricalDistribution):
                params[name] = d.choices[int(rng.integers(len(d.choices)))]
            elif isinstance(d, IntDistribution):
                params[name] = int(rng.integers(d.low, d.high + 1))
            elif d.log:
                params[name] = float(np.exp(rng.uniform(np.log(d.low), np.log(d.high))))
            else:
                params[name] = float(rng.uniform(d.low, d.high))
        study.add_trial(
            optuna.trial.create_trial(
                params=params, distributions=distributions, value=value(params, rng)
            )
        )
    return study


def _both(study, seed):
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return (
        get_param_importances(study, evaluator=FanovaImportanceEvaluator(seed=seed)),
        get_param_importances(study, evaluator=FanovaEvaluator(seed=seed)),
    )


@pytest.mark.integration
@pytest.mark.parametrize("seed", [0, 7])
def test_the_platform_search_space_gives_optunas_importances(seed):
    dists = _search_distributions()
    names = list(dists)

    def value(params, rng):  # two parameters matter, the rest is noise; integer values give ties
        return float(np.round(3 * np.log(params[names[0]]) + params[names[3]] + rng.normal(), 1))

    expected, got = _both(_study(dists, 80, value, seed), seed)
    assert list(got) == list(expected)  # the same order: the same ranking
    for name in expected:
        assert got[name] == pytest.approx(expected[name], abs=1e-12)
    assert max(got.values()) > 2 * min(got.values())  # a ranking, not a tie


@pytest.mark.integration
def test_a_categorical_parameter_and_a_single_value_one_are_optunas_too():
    dists = {
        "x": FloatDistribution(0.0, 1.0),
        "n": IntDistribution(1, 8, step=1),
        "c": CategoricalDistribution(["a", "b", "c"]),
        "fixed": FloatDistribution(0.5, 0.5),
    }

    def value(params, rng):
        return params["x"] + (params["c"] == "b") + 0.1 * rng.normal()

    expected, got = _both(_study(dists, 60, value), 0)
    assert set(got) == set(expected) == set(dists)
    for name in expected:
        assert got[name] == pytest.approx(expected[name], abs=1e-12)
    assert got["fixed"] == 0.0


def test_trees_of_constant_values_fail_as_optunas_do():
    dists = {"x": FloatDistribution(0.0, 1.0), "y": FloatDistribution(0.0, 1.0)}
    study = _study(dists, 20, lambda params, rng: 1.0)
    with pytest.raises(RuntimeError, match="zero total variance"):
        get_param_importances(study, evaluator=FanovaImportanceEvaluator(seed=0))
    with pytest.raises(RuntimeError, match="zero total variance"):
        get_param_importances(study, evaluator=FanovaEvaluator(seed=0))


def test_the_leaf_boxes_do_the_work_not_optunas_walk():
    """Optuna's evaluator fits and asks its ``_evaluator``: if a new Optuna renamed it, the
    numbers would stay right and the speed would silently go; this says so instead."""
    dists = {"x": FloatDistribution(0.0, 1.0), "y": FloatDistribution(1e-3, 1.0, log=True)}
    evaluator = FanovaEvaluator(seed=0)
    get_param_importances(
        _study(dists, 30, lambda p, rng: p["x"] + rng.normal()), evaluator=evaluator
    )
    assert len(evaluator._evaluator._trees) == 64


@pytest.mark.integration
def test_one_evaluator_on_two_studies_gives_each_its_own_importances():
    """A categorical parameter goes to Optuna's walk, fitted on the study asked about, not the last one."""
    dists = {"x": FloatDistribution(0.0, 1.0), "c": CategoricalDistribution(["a", "b", "c"])}
    first = _study(dists, 40, lambda p, rng: p["x"] + 0.1 * rng.normal(), seed=1)
    second = _study(dists, 40, lambda p, rng: float(p["c"] == "b") + 0.1 * rng.normal(), seed=2)
    evaluator = FanovaEvaluator(seed=0)
    get_param_importances(first, evaluator=evaluator)
    got = get_param_importances(second, evaluator=evaluator)
    expected = get_param_importances(second, evaluator=FanovaImportanceEvaluator(seed=0))
    for name in expected:
        assert got[name] == pytest.approx(expected[name], abs=1e-12)
