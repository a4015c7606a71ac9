"""Networks: the activation and the initialisations as recorded options (``agents.networks``)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents import networks, static
from agents.networks import make_networks


def _layers(params):
    """[(kernel, bias)] of an MLP's Dense layers, in order."""
    p = params["params"]
    return [
        (np.asarray(p[f"Dense_{i}"]["kernel"]), np.asarray(p[f"Dense_{i}"]["bias"]))
        for i in range(len(p))
    ]


def _init(hidden=(64, 64), out=3, inputs=400, seed=0, **options):
    actor, critic = make_networks(hidden, out, **options)
    x = jnp.zeros((inputs,))
    return (
        actor,
        actor.init(jax.random.PRNGKey(seed), x),
        critic,
        critic.init(jax.random.PRNGKey(seed + 1), x),
    )


def test_the_option_names_are_the_static_configs():
    assert tuple(networks.ACTIVATIONS) == static.ACTIVATIONS
    assert networks.KERNEL_INITS == static.KERNEL_INITS and networks.BIAS_INITS == static.BIAS_INITS


@pytest.mark.slow
@pytest.mark.parametrize(
    "activation, f",
    [
        ("relu", lambda z: np.maximum(z, 0.0)),
        ("silu", lambda z: z / (1.0 + np.exp(-z))),
        ("tanh", np.tanh),
    ],
)
def test_the_hidden_layers_apply_the_activation(activation, f):
    actor, params, _, _ = _init(
        hidden=(16, 8), inputs=5, activation=activation, bias_init="uniform"
    )
    x = np.random.default_rng(0).normal(size=(7, 5)).astype(np.float32)
    (w1, b1), (w2, b2), (w3, b3) = _layers(params)
    expected = f(f(x @ w1 + b1) @ w2 + b2) @ w3 + b3
    np.testing.assert_allclose(np.asarray(actor.apply(params, x)), expected, rtol=2e-5, atol=2e-6)


@pytest.mark.slow
def test_orthogonal_kernels_have_the_gains_and_zero_biases():
    _, actor, _, critic = _init(hidden=(64, 64))
    for params, out_gain in ((actor, 0.01), (critic, 1.0)):
        layers = _layers(params)
        for (w, b), gain in zip(layers, (np.sqrt(2.0), np.sqrt(2.0), out_gain)):
            rows, cols = w.shape
            gram = (
                w.T @ w if rows >= cols else w @ w.T
            )  # orthonormal columns (or rows) times the gain
            np.testing.assert_allclose(
                gram, gain**2 * np.eye(min(rows, cols)), atol=1e-4 * max(gain**2, 1e-2)
            )
            assert not b.any()


@pytest.mark.slow
def test_lecun_normal_kernels_are_flax_defaults_on_every_layer():
    _, actor, _, critic = _init(hidden=(256, 256), kernel_init="lecun_normal")
    for params in (actor, critic):
        for w, b in _layers(params):
            fan_in = w.shape[0]
            # a truncated normal of variance 1 / fan_in, cut at 2 standard deviations: no gains, no outliers
            assert np.var(w) * fan_in == pytest.approx(1.0, rel=0.15 if w.size > 1000 else 0.6)
            assert np.abs(w).max() <= 2.0 * np.sqrt(1.0 / fan_in) / 0.87962566103423978 + 1e-6
            assert not b.any()
    # the policy's output layer keeps its variance 1 / fan_in: no 0.01 gain as under 'orthogonal'
    assert np.std(_layers(actor)[-1][0]) > 0.03


@pytest.mark.slow
def test_uniform_biases_lie_in_zero_to_five_hundredths():
    _, actor, _, critic = _init(hidden=(256, 256), bias_init="uniform")
    for params in (actor, critic):
        for _, b in _layers(params):
            assert b.min() >= 0.0 and b.max() < networks.UNIFORM_BIAS_SCALE
            if b.size > 100:
                assert b.mean() == pytest.approx(networks.UNIFORM_BIAS_SCALE / 2, rel=0.2)


@pytest.mark.slow
def test_the_initialisations_are_the_options_named():
    base = _layers(_init()[1])
    assert all(
        np.array_equal(a[0], b[0]) for a, b in zip(base, _layers(_init(bias_init="uniform")[1]))
    )
    assert not np.array_equal(base[0][0], _layers(_init(kernel_init="lecun_normal")[1])[0][0])


@pytest.mark.parametrize(
    "option, value", [("activation", "gelu"), ("kernel_init", "xavier"), ("bias_init", "ones")]
)
def test_unknown_options_are_refused_with_the_allowed_ones(option, value):
    with pytest.raises(ValueError, match=f"{option} '{value}' is not allowed; allowed: "):
        make_networks((8,), 2, **{option: value})
    with pytest.raises(ValueError, match=f"{option} '{value}' is not allowed; allowed: "):
        static.StaticConfig(4, 8, 1, 1, 64, 1, 2, 2, 1, 8, **{option: value})
