import jax.numpy as jnp
import numpy as np
import pytest

from agents import outer


def hp(sigma=1.0, mu=0.0, alpha=0.0, beta=0.0):
    return outer.OuterHParams(jnp.float32(sigma), jnp.float32(mu), jnp.float32(alpha), jnp.float32(beta))


def two_steps(h):
    """theta_0 = 1; inner solutions move by g_0 = 2, g_1 = -1 from the behaviour params."""
    theta = {"w": jnp.array([1.0])}
    st = outer.init(theta)
    thetas, starts = [theta], []
    for g in (2.0, -1.0):
        starts.append(outer.inner_start(theta, st, h))
        theta_star = {"w": theta["w"] + g}
        theta, st = outer.update(theta, theta_star, st, h)
        thetas.append(theta)
    return [float(t["w"][0]) for t in thetas], [float(s["w"][0]) for s in starts], st


def test_baseline_is_ppo():
    thetas, starts, _ = two_steps(hp())
    assert thetas == [1.0, 3.0, 2.0]
    assert starts == [1.0, 3.0]


def test_outer_lr_closed_form():
    thetas, _, _ = two_steps(hp(sigma=1.5))
    # theta_1 = 1 + 1.5*2 = 4 ; theta_2 = 4 + 1.5*(-1) = 2.5
    assert thetas == pytest.approx([1.0, 4.0, 2.5])


def test_nesterov_closed_form():
    s, mu = 0.5, 0.8
    thetas, _, st = two_steps(hp(sigma=s, mu=mu))
    m1 = 2.0
    t1 = 1.0 + s * (2.0 + mu * m1)
    m2 = mu * m1 + (-1.0)
    t2 = t1 + s * (-1.0 + mu * m2)
    assert thetas == pytest.approx([1.0, t1, t2])
    assert float(st.nesterov["w"][0]) == pytest.approx(m2)


def test_biased_init_closed_form():
    a, b = 0.5, 0.75
    thetas, starts, st = two_steps(hp(alpha=a, beta=b))
    # g is measured from the behaviour params; theta_{k+1} = theta*_k
    assert thetas == pytest.approx([1.0, 3.0, 2.0])
    b1 = (1 - b) * 2.0
    assert starts == pytest.approx([1.0, 3.0 + a * b1])
    assert float(st.bias["w"][0]) == pytest.approx(b * b1 + (1 - b) * (-1.0))


def test_baseline_values_bit_identical():
    rng = np.random.default_rng(1)
    theta = {"w": jnp.array(rng.normal(size=64), jnp.float32)}
    star = {"w": theta["w"] + jnp.array(rng.normal(size=64), jnp.float32)}
    new, _ = outer.update(theta, star, outer.init(theta), hp(beta=0.9))
    assert np.array_equal(np.asarray(new["w"]), np.asarray(star["w"]))
    start = outer.inner_start(theta, outer.init(theta)._replace(bias=star), hp())
    assert np.array_equal(np.asarray(start["w"]), np.asarray(theta["w"]))
