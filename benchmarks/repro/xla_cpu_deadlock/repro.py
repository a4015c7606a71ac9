"""jaxlib 0.10.2, XLA:CPU: the vmapped orthogonal init of two MLPs hangs a 2-thread pool.

Run: taskset -c 0,1 python repro.py [--pure]   (README.md here: what it prints and why)
"""

import os
import sys

import flax.linen as nn
import jax
import jax.numpy as jnp

if "--pure" in sys.argv:  # the fix: the same matrices without LAPACK (agents/orthogonal.py)
    from agents.orthogonal import orthogonal
else:
    orthogonal = nn.initializers.orthogonal  # jnp.linalg.qr: lapack_sgeqrf_ffi + lapack_sorgqr_ffi


class MLP(nn.Module):  # the paper's breakout networks: 400 -> 256 -> 256 -> 3
    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width in (256, 256):
            x = nn.silu(nn.Dense(width, kernel_init=orthogonal(1.0))(x))
        return nn.Dense(3, kernel_init=orthogonal(1.0))(x)


def init(key: jax.Array) -> tuple:  # an actor and a critic, independent: XLA runs them at once
    k1, k2 = jax.random.split(key)
    return MLP().init(k1, jnp.zeros(400)), MLP().init(k2, jnp.zeros(400))


print(
    f"jax {jax.__version__}, {jax.devices()[0].platform}, cores {sorted(os.sched_getaffinity(0))}",
    "pure" if "--pure" in sys.argv else "lapack",
    flush=True,
)
f = jax.jit(jax.vmap(init))  # 4 agents: each QR is one batched LAPACK call
for i in range(20):
    jax.block_until_ready(f(jax.random.split(jax.random.PRNGKey(i), 4)))
    print(f"call {i} done", flush=True)
print("no hang")
