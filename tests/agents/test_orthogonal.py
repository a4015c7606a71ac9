"""Orthogonal init without LAPACK: jax's matrices, and no LAPACK call left in the trainer's programs."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents.config import HParams
from agents.envs import make_env
from agents.orthogonal import orthogonal, q_factor
from agents.trainer import make_trainer
from studies import tasks
from tests.agents.test_trainer import TINY


@pytest.mark.slow
@pytest.mark.parametrize(
    "shape", [(400, 256), (256, 256), (256, 3), (3, 256), (8, 1), (1, 8), (4, 2, 6)]
)
def test_same_matrices_as_jax_from_the_same_key(shape):
    key = jax.random.PRNGKey(7)
    ours = np.asarray(orthogonal(1.3)(key, shape))
    theirs = np.asarray(jax.nn.initializers.orthogonal(1.3)(key, shape))
    assert ours.shape == theirs.shape == shape
    np.testing.assert_allclose(ours, theirs, atol=2e-5)


def test_q_factor_is_orthonormal_with_positive_r_diagonal():
    a = jax.random.normal(jax.random.PRNGKey(0), (50, 20))
    q = np.asarray(q_factor(a))
    np.testing.assert_allclose(q.T @ q, np.eye(20), atol=1e-5)
    r = q.T @ np.asarray(a)  # a = q r, r upper triangular with a positive diagonal
    assert np.all(np.diag(r) > 0)
    np.testing.assert_allclose(np.tril(r, -1), 0.0, atol=1e-4)
    with pytest.raises(ValueError, match="rows >= columns"):
        q_factor(a.T)


def test_vmapped_init_has_no_custom_call():
    """A batched LAPACK call deadlocks XLA:CPU's thread pool (agents/orthogonal.py): the
    trainer's init, vmapped over agents as ``agents.run`` compiles it, must contain none."""
    trainer = make_trainer(make_env(tasks.get("cartpole")), TINY)
    keys = jnp.stack([jax.random.PRNGKey(s) for s in range(3)])
    hp = HParams(*(jnp.zeros(3) for _ in HParams._fields))
    text = jax.jit(jax.vmap(trainer.init)).lower(keys, hp).as_text()
    assert re.findall(r"custom_call @(\w+)", text) == []
    qr_text = (
        jax.jit(jax.vmap(lambda k: jax.nn.initializers.orthogonal()(k, (4, 4))))
        .lower(keys)
        .as_text()
    )
    assert "lapack" in qr_text  # the check above would see a LAPACK call if there were one
