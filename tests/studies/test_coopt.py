"""The co-optimisation data (``studies.coopt``): read from the registry, never written out."""

import optuna
import pytest

from studies import coopt as C
from studies import methods as M
from studies.search_space import BASELINE_SPACE, decimals


@pytest.mark.parametrize("method", M.OUTER_METHODS)
def test_the_space_is_the_baselines_and_the_grid_axes_as_intervals(method):
    space = C.space(method)
    grid = M.get(method).grid
    assert space[: len(BASELINE_SPACE)] == BASELINE_SPACE
    outer = space[len(BASELINE_SPACE) :]
    assert [d.name for d in outer] == list(M.get(method).axes)
    for d in outer:
        assert (d.low, d.high) == grid.bounds(d.name) and d.low < d.high
        assert d.scale == C.axis_scale(grid.values(d.name))


def test_log_spaced_axes_are_searched_on_a_log_scale():
    assert C.axis_scale(decimals(1, 40)) == "uniform"  # the paper's grids are arithmetic
    assert C.axis_scale(decimals(0, 9)) == "uniform"
    assert C.axis_scale((1e-4, 1e-3, 1e-2, 1e-1)) == "log"
    assert (
        C.axis_scale((1e-4, 3e-4, 1e-3, 3e-3, 1e-2)) == "log"
    )  # about log-spaced, as written by hand
    assert C.axis_scale((5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3)) == "log"  # a 1-2-5 ladder
    assert C.axis_scale((0.0, 1e-3, 1e-2)) == "uniform"  # 0 has no logarithm
    assert C.axis_scale((0.5, 0.6)) == "uniform"  # two points say nothing of the spacing


def test_a_log_dimension_reaches_optuna_as_a_log_distribution():
    from studies.search_space import Dimension
    from sweeper.stages.baseline import suggest_baseline

    trial = optuna.create_study().ask()
    values = suggest_baseline(
        trial,
        {},
        (Dimension("bias_lr", "log", 1e-3, 1.0), Dimension("outer_lr", "uniform", 0.1, 4)),
    )
    assert trial.distributions["bias_lr"].log and not trial.distributions["outer_lr"].log
    assert 1e-3 <= values["bias_lr"] <= 1.0 and 0.1 <= values["outer_lr"] <= 4


def test_each_outer_method_has_a_variant_with_its_rule_and_its_own_label_and_colour():
    assert C.names() == tuple(f"coopt-{m}" for m in M.OUTER_METHODS)
    assert not set(C.names()) & set(M.METHODS)  # the protocol's methods are unchanged
    assert C.run_methods() == (*M.METHODS, *C.names())
    for m in M.OUTER_METHODS:
        v = C.get(C.name(m))
        base = M.get(m)
        assert C.base_of(v.name) == m and C.rule_of(v.name) == m and v.outer == base.outer
        assert (
            v.label == f"{base.label} (co-opt.)"
            and v.colour != base.colour
            and v.colour.startswith("#")
        )
        assert v.defaults == base.defaults and v.grid is None
        assert not v.is_outer  # tuned by TPE, not gridded
    assert (
        C.base_of("coopt-baseline") is None
        and C.base_of("outer-lr") is None
        and C.rule_of("baseline") == "baseline"
    )
    with pytest.raises(KeyError, match="allowed: baseline"):
        C.get("coopt-sgd")


@pytest.mark.parametrize("bad", ["baseline", "sgd", "coopt-outer-lr"])
def test_only_outer_methods_can_be_co_optimised(bad):
    with pytest.raises(ValueError, match=f"allowed: {', '.join(M.OUTER_METHODS)}$"):
        C.check_outer(bad)
