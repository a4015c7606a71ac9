"""Action heads: the tanh-squashed Gaussian's log-probability and entropy in both modes, the
'clipped' and 'sampled' ones checked against the paper's library (Stoix 2024's
``AffineTanhTransformedDistribution`` on TFP 0.24, values computed in its peer venv)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents.distributions import TanhGaussianHead

LOC = np.array([0.0, 0.5, -1.0, 2.0, 0.0, -3.0], np.float32)
SCALE = np.array([0.7, 0.3, 1.2, 0.5, 0.05, 0.4], np.float32)
U = np.array(
    [0.3, -0.8, 1.5, 5.0, -6.0, -2.0], np.float32
)  # tanh(5.0), tanh(-6.0): past the 1e-3 edges
# Stoix: AffineTanhTransformedDistribution(Normal(LOC, SCALE), -1, 1).log_prob(tanh(U)) per dimension,
# and its bijector's forward_log_det_jacobian(U) (benchmarks/peers/stoix, TFP 0.24, jax 0.4.30)
STOIX_LOG_PROB = [
    -0.5654186606407166,
    -8.52234935760498,
    -1.5605181455612183,
    -1.8397650718688965,
    -2886.65771484375,
    -0.4776425361633301,
]
STOIX_FLDJ = [
    -0.08868163824081421,
    -0.5815072059631348,
    -1.7108802795410156,
    -8.61379623413086,
    -10.613717079162598,
    -2.650005340576172,
]


def raw_scale(scale):
    return np.log(np.expm1(scale - 1e-3))  # softplus^-1: the head adds 1e-3


def out_of(loc, scale):
    return jnp.asarray(np.concatenate([loc, raw_scale(scale)]))


def per_dim(head, fn, loc, scale, x):
    return np.array(
        [
            float(fn(head, out_of(loc[i : i + 1], scale[i : i + 1]), jnp.asarray(x[i : i + 1])))
            for i in range(len(loc))
        ]
    )


@pytest.mark.slow
def test_clipped_log_prob_is_the_librarys():
    head = TanhGaussianHead(1, log_prob_mode="clipped")
    got = per_dim(head, lambda h, o, u: h.log_prob(o, u, None), LOC, SCALE, U)
    np.testing.assert_allclose(got, STOIX_LOG_PROB, rtol=2e-4)


def test_exact_log_prob_is_the_pre_tanh_gaussian_and_differs_at_the_edges():
    exact = TanhGaussianHead(1)
    clipped = TanhGaussianHead(1, log_prob_mode="clipped")
    e = per_dim(exact, lambda h, o, u: h.log_prob(o, u, None), LOC, SCALE, U)
    gauss = -0.5 * ((U - LOC) / SCALE) ** 2 - np.log(SCALE) - 0.5 * math.log(2 * math.pi)
    np.testing.assert_allclose(e, gauss, rtol=1e-5)
    c = per_dim(clipped, lambda h, o, u: h.log_prob(o, u, None), LOC, SCALE, U)
    inside = np.abs(np.tanh(U)) < 1 - 1e-3
    # inside the edges the two differ by the Jacobian only, which does not depend on the parameters
    np.testing.assert_allclose(c[inside], (e - np.log1p(-(np.tanh(U) ** 2)))[inside], rtol=1e-3)
    assert not np.allclose(c[~inside], (e - np.log1p(-(np.tanh(U) ** 2)))[~inside], rtol=1e-2)


def test_sampled_entropy_adds_the_librarys_log_det_at_one_sample():
    head = TanhGaussianHead(1, entropy_mode="sampled")
    gaussian = TanhGaussianHead(1)
    key = jax.random.PRNGKey(3)
    for i in range(len(LOC)):
        o = out_of(LOC[i : i + 1], SCALE[i : i + 1])
        u = LOC[i] + SCALE[i] * float(jax.random.normal(key, (1,))[0])
        expected = float(gaussian.entropy(o, None)) + 2.0 * (
            math.log(2.0) - u - math.log1p(math.exp(-2.0 * u))
        )
        assert float(head.entropy(o, None, key)) == pytest.approx(expected, rel=1e-4, abs=1e-4)
    # the log-determinant itself is the library's bijector's, at U
    log_det = 2.0 * (np.log(2.0) - U - np.logaddexp(0.0, -2.0 * U))
    np.testing.assert_allclose(log_det, STOIX_FLDJ, rtol=1e-5)
    with pytest.raises(ValueError, match="needs a key"):
        head.entropy(out_of(LOC[:1], SCALE[:1]), None)


def test_modes_are_checked():
    with pytest.raises(ValueError, match="allowed: exact, clipped"):
        TanhGaussianHead(2, log_prob_mode="tfp")
