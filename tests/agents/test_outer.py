import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from agents import outer
from studies.hparams import BASELINE_OUTER


def hp(sigma=1.0, mu=0.0, alpha=0.0, beta=0.0, **adaptive):
    """OuterHParams at baseline values but for those given (adaptive: adam_lr=..., outer_reset_every=...)."""
    values = dict(
        BASELINE_OUTER,
        outer_lr=sigma,
        outer_momentum=mu,
        bias_lr=alpha,
        bias_momentum=beta,
        **adaptive,
    )
    return outer.OuterHParams(*(jnp.float32(values[f]) for f in outer.OuterHParams._fields))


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
    assert float(outer.momentum(st)["w"][0]) == pytest.approx(m2)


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
    # any bias momentum, Adam and RMSProp decays: at rate 0 they are no step
    new, _ = outer.update(
        theta, star, outer.init(theta), hp(beta=0.9, adam_b1=0.3, adam_b2=0.5, rmsprop_decay=0.1)
    )
    assert np.array_equal(np.asarray(new["w"]), np.asarray(star["w"]))
    start = outer.inner_start(theta, outer.init(theta)._replace(bias=star), hp())
    assert np.array_equal(np.asarray(start["w"]), np.asarray(theta["w"]))


# ---------------------------------------------------------------- the rule as optax transformations


def old_update(params, params_star, m_prev, sigma, mu):
    """The outer step's closed form as agents/outer.py computed it before issue 26 (git 7ccd3b6):
    the reference that outer-LR and outer-Nesterov must reproduce bit for bit."""
    g = jax.tree.map(lambda s, p: s - p, params_star, params)
    m = jax.tree.map(lambda m_, g_: mu * m_ + g_, m_prev, g)
    new = jax.tree.map(
        lambda s, g_, m_: s + (sigma - 1.0) * g_ + sigma * mu * m_, params_star, g, m
    )
    return new, m


def random_walk(steps=12, n=257, seed=0):
    """Behaviour parameters and inner solutions of ``steps`` outer steps: theta_0 and g_k drawn at
    random, float32 [n] per leaf, two leaves."""
    rng = np.random.default_rng(seed)
    theta0 = {
        "a": jnp.array(rng.normal(size=n), jnp.float32),
        "b": jnp.array(rng.normal(size=(3, 5)), jnp.float32),
    }
    gs = [
        jax.tree.map(lambda x: jnp.array(rng.normal(size=x.shape) * 1e-2, jnp.float32), theta0)
        for _ in range(steps)
    ]
    return theta0, gs


# XLA's default backend level, as the platform compiles by default (agents.run, level 'default'). At
# the test suite's level 0 (tests/conftest.py) LLVM contracts a multiply-add to a fused multiply-add
# in some kernels and not in others, by what else the kernel holds (the rule's selects make this
# one contract, the bare closed form's does not), so two programs of the same arithmetic round
# differently; at the default level both contract. (The trainer's tests compare whole programs
# with the trainer before this rule, at both levels: tests/agents/test_trainer.py.)
XLA_DEFAULT = {
    "xla_backend_optimization_level": 3,
    "xla_llvm_disable_expensive_passes": False,
    "xla_cpu_use_fusion_emitters": True,
}


def compiled(f, *args):
    return jax.jit(f).lower(*args).compile(compiler_options=XLA_DEFAULT)


def run_rule(h, theta0, gs, lr_frac=1.0):
    theta, st, out = theta0, outer.init(theta0), []
    step = compiled(outer.update, theta0, theta0, st, h, jnp.float32(lr_frac))
    lr_frac = jnp.float32(lr_frac)
    for g in gs:
        star = jax.tree.map(lambda t, d: t + d, theta, g)
        theta, st = step(theta, star, st, h, lr_frac)
        out.append(theta)
    return out, st


@pytest.mark.parametrize(
    "sigma,mu", [(1.0, 0.0), (1.6, 0.0), (0.3, 0.0), (0.7, 0.5), (0.5, 0.9), (1.0, 0.3)]
)
def test_outer_lr_and_nesterov_are_the_old_closed_form_bit_for_bit(sigma, mu):
    theta0, gs = random_walk()
    new, _ = run_rule(hp(sigma=sigma, mu=mu), theta0, gs)
    old_step = compiled(old_update, theta0, theta0, theta0, jnp.float32(sigma), jnp.float32(mu))
    theta, m = theta0, jax.tree.map(jnp.zeros_like, theta0)
    for k, g in enumerate(gs):
        star = jax.tree.map(lambda t, d: t + d, theta, g)
        theta, m = old_step(theta, star, m, jnp.float32(sigma), jnp.float32(mu))
        for a, b in zip(jax.tree.leaves(theta), jax.tree.leaves(new[k])):
            assert np.array_equal(np.asarray(a), np.asarray(b)), (sigma, mu, k)


@pytest.mark.parametrize("sigma,mu", [(1.6, 0.0), (0.7, 0.5), (0.5, 0.9)])
def test_the_sgd_part_is_optax_sgd_with_nesterov_on_the_descent_gradient(sigma, mu):
    theta0, gs = random_walk(seed=1)
    new, _ = run_rule(hp(sigma=sigma, mu=mu), theta0, gs)
    opt = optax.sgd(sigma, momentum=mu, nesterov=True)
    theta, st = theta0, opt.init(theta0)
    for k, g in enumerate(gs):
        u, st = opt.update(
            jax.tree.map(jnp.negative, g), st, theta
        )  # optax descends: the gradient is -g
        theta = optax.apply_updates(theta, u)
        for a, b in zip(jax.tree.leaves(theta), jax.tree.leaves(new[k])):
            np.testing.assert_allclose(
                np.asarray(b), np.asarray(a), rtol=2e-6, atol=1e-6
            )  # a few ulps


def test_outer_adam_is_theta_plus_optax_adam_of_the_outer_gradient():
    theta0, gs = random_walk(seed=2)
    lr, b1, b2, frac = 1e-3, 0.8, 0.95, 0.6
    new, st = run_rule(hp(sigma=0.0, adam_lr=lr, adam_b1=b1, adam_b2=b2), theta0, gs, lr_frac=frac)
    adam = optax.scale_by_adam(b1, b2, outer.ADAM_EPS)
    theta, ast = theta0, adam.init(theta0)
    for k, g in enumerate(gs):
        d, ast = adam.update(g, ast)
        theta = jax.tree.map(lambda t, d_: t + lr * frac * d_, theta, d)
        for a, b in zip(jax.tree.leaves(theta), jax.tree.leaves(new[k])):
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=2e-6, atol=1e-7)
    # sigma = 0: no SGD step, theta_k itself, so the first step is lr x frac x sign(g) per coordinate exactly
    first = np.asarray(new[0]["a"]) - np.asarray(theta0["a"])
    np.testing.assert_allclose(np.abs(first), lr * frac, rtol=1e-3)
    assert np.array_equal(np.sign(first), np.sign(np.asarray(gs[0]["a"])))
    assert int(st.adam[0].count) == len(gs)


def test_outer_rmsprop_is_theta_plus_rmsprop_of_the_outer_gradient():
    theta0, gs = random_walk(seed=3)
    lr, decay = 2e-3, 0.9
    new, _ = run_rule(hp(sigma=0.0, rmsprop_lr=lr, rmsprop_decay=decay), theta0, gs)
    theta, nu = {k: np.asarray(v, np.float64) for k, v in theta0.items()}, {k: 0.0 for k in theta0}
    for k, g in enumerate(gs):
        for name in theta:
            g_ = np.asarray(g[name], np.float64)
            nu[name] = (
                decay * nu[name] + (1 - decay) * g_**2
            )  # no bias correction, eps outside the root
            theta[name] = theta[name] + lr * g_ / (np.sqrt(nu[name]) + outer.RMSPROP_EPS)
        for name in theta:
            np.testing.assert_allclose(np.asarray(new[k][name]), theta[name], rtol=2e-6, atol=1e-6)
    # the first step is lr / sqrt(1 - decay) per coordinate
    first = np.abs(np.asarray(new[0]["a"]) - np.asarray(theta0["a"]))
    np.testing.assert_allclose(first, lr / np.sqrt(1 - decay), rtol=1e-3)


def test_the_adaptive_steps_have_no_identity_point():
    # whatever the rate and decay, a normalised step is not g: theta_{k+1} != theta*_k
    theta0, gs = random_walk(steps=1, seed=4)
    star = jax.tree.map(lambda t, d: t + d, theta0, gs[0])
    for h in (
        hp(sigma=0.0, adam_lr=1e-2),
        hp(sigma=0.0, adam_lr=1e-2, adam_b1=0.0, adam_b2=0.0),
        hp(sigma=0.0, rmsprop_lr=1e-2),
        hp(sigma=0.0, rmsprop_lr=1e-2, rmsprop_decay=0.0),
    ):
        new, _ = outer.update(theta0, star, outer.init(theta0), h)
        assert not np.allclose(np.asarray(new["a"]), np.asarray(star["a"]), atol=1e-4)


def test_reset_every_n_outer_steps_restarts_the_buffers():
    theta0, gs = random_walk(steps=7, seed=5)
    h = dict(sigma=0.7, mu=0.5, adam_lr=1e-3, rmsprop_lr=1e-3)
    kept, st_kept = run_rule(hp(**h), theta0, gs)
    reset, st_reset = run_rule(hp(**h, outer_reset_every=3), theta0, gs)
    # the same first 3 steps; the 3rd step's buffers are then reset, so step 4 starts afresh
    for k in range(3):
        assert all(
            np.array_equal(a, b)
            for a, b in zip(jax.tree.leaves(kept[k]), jax.tree.leaves(reset[k]))
        )
    assert not np.allclose(np.asarray(kept[3]["a"]), np.asarray(reset[3]["a"]))
    # after 7 steps with a reset after steps 3 and 6, the states are those of the 7th step alone
    assert int(st_reset.adam[0].count) == 1 and int(st_kept.adam[0].count) == 7
    assert int(st_reset.steps) == int(st_kept.steps) == 7
    g7 = np.asarray(gs[6]["a"])  # the 7th outer gradient, up to the rounding of (theta + g) - theta
    np.testing.assert_allclose(np.asarray(outer.momentum(st_reset)["a"]), g7, rtol=0, atol=3e-7)
    np.testing.assert_allclose(
        np.asarray(st_reset.rmsprop[0].nu["a"]), (1 - 0.9) * g7**2, rtol=1e-3, atol=1e-12
    )
    assert not np.allclose(np.asarray(outer.momentum(st_kept)["a"]), g7)
    # the reset leaves the bias buffer alone: one step from buffers b0, m0 with a reset after it
    theta = {"w": jnp.array([1.0, 2.0])}
    st = outer.init(theta)._replace(
        bias={"w": jnp.array([0.5, -0.5])},
        nesterov=(optax.TraceState(trace={"w": jnp.array([3.0, 3.0])}), optax.EmptyState()),
    )
    _, st = outer.update(
        theta,
        {"w": jnp.array([2.0, 2.0])},
        st,
        hp(sigma=0.7, mu=0.5, beta=0.5, outer_reset_every=1),
    )
    assert np.asarray(st.bias["w"]).tolist() == [0.5 * 0.5 + 0.5 * 1.0, 0.5 * -0.5 + 0.5 * 0.0]
    assert np.asarray(outer.momentum(st)["w"]).tolist() == [0.0, 0.0]


def test_reset_at_baseline_values_is_still_ppo():
    theta0, gs = random_walk(steps=4, seed=6)
    ppo, _ = run_rule(hp(), theta0, gs)
    reset, _ = run_rule(hp(outer_reset_every=1), theta0, gs)
    theta = theta0
    for k, g in enumerate(gs):
        theta = jax.tree.map(lambda t, d: t + d, theta, g)
        for a, b, c in zip(
            jax.tree.leaves(theta), jax.tree.leaves(ppo[k]), jax.tree.leaves(reset[k])
        ):
            assert np.array_equal(np.asarray(a), np.asarray(b)) and np.array_equal(
                np.asarray(a), np.asarray(c)
            )
