import jax.numpy as jnp
import numpy as np
import pytest

from agents import losses


def naive_gae(rewards, values, next_values, terminated, done, gamma, lam):
    T, B = rewards.shape
    adv = np.zeros((T, B))
    for b in range(B):
        running = 0.0
        for t in reversed(range(T)):
            boot = 0.0 if terminated[t, b] else next_values[t, b]
            delta = rewards[t, b] + gamma * boot - values[t, b]
            running = delta + gamma * lam * (0.0 if done[t, b] else running)
            adv[t, b] = running
    return adv


def test_gae_hand_computed_single_env():
    # T=3, one env, no episode end. gamma=0.5, lambda=0.5.
    r = jnp.array([[1.0], [2.0], [3.0]])
    v = jnp.array([[0.5], [1.0], [1.5]])
    nv = jnp.array([[1.0], [1.5], [2.0]])
    f = jnp.zeros((3, 1), bool)
    adv, tgt = losses.gae(r, v, nv, f, f, 0.5, 0.5)
    d2 = 3 + 0.5 * 2.0 - 1.5  # 2.5
    d1 = 2 + 0.5 * 1.5 - 1.0  # 1.75
    d0 = 1 + 0.5 * 1.0 - 0.5  # 1.0
    a2 = d2
    a1 = d1 + 0.25 * a2  # 2.375
    a0 = d0 + 0.25 * a1  # 1.59375
    np.testing.assert_allclose(adv[:, 0], [a0, a1, a2], rtol=1e-6)
    np.testing.assert_allclose(tgt[:, 0], [a0 + 0.5, a1 + 1.0, a2 + 1.5], rtol=1e-6)


def test_gae_termination_vs_truncation():
    r = jnp.array([[1.0, 1.0], [1.0, 1.0]])
    v = jnp.zeros((2, 2))
    nv = jnp.full((2, 2), 10.0)
    # env 0 terminates at t=0, env 1 is truncated at t=0; both continue afterwards
    term = jnp.array([[True, False], [False, False]])
    done = jnp.array([[True, True], [False, False]])
    adv, _ = losses.gae(r, v, nv, term, done, 0.9, 1.0)
    assert float(adv[0, 0]) == pytest.approx(1.0)  # no bootstrap, trace cut
    assert float(adv[0, 1]) == pytest.approx(
        1.0 + 0.9 * 10.0
    )  # bootstraps through truncation, trace cut
    assert float(adv[1, 0]) == pytest.approx(1.0 + 9.0)


def test_gae_drop_zeroes_the_truncated_step_and_bootstraps_before_it():
    # one env: t=0, t=1 go on, t=2 is truncated; gamma 0.5, lambda 1
    r = jnp.array([[1.0], [2.0], [3.0]])
    v = jnp.array([[0.5], [1.0], [1.5]])
    nv = jnp.array([[1.0], [1.5], [9.0]])
    term = jnp.zeros((3, 1), bool)
    done = jnp.array([[False], [False], [True]])
    adv, tgt = losses.gae(r, v, nv, term, done, 0.5, 1.0, dropped=done)
    a1 = 2 + 0.5 * 1.5 - 1.0  # bootstraps V(obs of the truncated step); the trace stops there
    a0 = (1 + 0.5 * 1.0 - 0.5) + 0.5 * a1
    np.testing.assert_allclose(adv[:, 0], [a0, a1, 0.0], rtol=1e-6)
    np.testing.assert_allclose(tgt[2, 0], 1.5)  # the truncated step's target is its own value


def test_gae_matches_naive_loop():
    rng = np.random.default_rng(0)
    T, B = 17, 5
    r, v, nv = (rng.normal(size=(T, B)) for _ in range(3))
    done = rng.random((T, B)) < 0.2
    term = done & (rng.random((T, B)) < 0.5)
    adv, tgt = losses.gae(
        jnp.array(r), jnp.array(v), jnp.array(nv), jnp.array(term), jnp.array(done), 0.97, 0.9
    )
    expect = naive_gae(r, v, nv, term, done, 0.97, 0.9)
    np.testing.assert_allclose(np.asarray(adv), expect, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(tgt), expect + v, rtol=1e-5, atol=1e-5)


def test_clipped_surrogate_hand_computed():
    # ratios 1.5 (A=+1, clipped to 1.2), 0.5 (A=+1, min picks 0.5), 1.5 (A=-1, min picks -1.5), 0.5 (A=-1, clipped -0.8)
    old = jnp.zeros(4)
    new = jnp.log(jnp.array([1.5, 0.5, 1.5, 0.5]))
    adv = jnp.array([1.0, 1.0, -1.0, -1.0])
    loss, info = losses.clipped_surrogate(new, old, adv, 0.2)
    assert float(loss) == pytest.approx(-(1.2 + 0.5 - 1.5 - 0.8) / 4)
    assert float(info["clip_fraction"]) == pytest.approx(1.0)


def test_clipped_value_loss_hand_computed():
    v = jnp.array([2.0, 0.0])
    v_old = jnp.array([1.0, 1.0])
    tgt = jnp.array([3.0, 1.5])
    # eps 0.5: V_clip = [1.5, 0.5]; errors: (1, 1.5^2=2.25)->max(1, 2.25)=2.25 ; (2.25, 1.0)->2.25
    loss, _ = losses.clipped_value_loss(v, v_old, tgt, 0.5)
    assert float(loss) == pytest.approx(0.5 * (2.25 + 2.25) / 2)


def test_standardise():
    x = jnp.array([1.0, 2.0, 3.0, 4.0])
    y = losses.standardise(x)
    assert float(y.mean()) == pytest.approx(0.0, abs=1e-6)
    assert float(y.std()) == pytest.approx(1.0, rel=1e-5)


def test_standardise_batch_is_jax_standardize_over_the_whole_rollout():
    x = jnp.array([[1.0, 2.0], [3.0, 6.0]])  # mean 3, var (4 + 1 + 0 + 9) / 4 = 3.5
    y = losses.standardise_batch(x)
    expected = (np.array([[1.0, 2.0], [3.0, 6.0]]) - 3.0) / np.sqrt(3.5 + 1e-5)
    np.testing.assert_allclose(np.asarray(y), expected, rtol=1e-6)
    # a constant rollout: no division by zero (epsilon under the root)
    assert np.all(np.asarray(losses.standardise_batch(jnp.ones((3, 2)))) == 0.0)
