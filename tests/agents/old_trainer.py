"""The trainer as an older commit had it, run on this machine: the reference of the bit-for-bit tests
in ``tests/agents/test_trainer.py``.

A trained agent's parameters depend in their low bits on the CPU that XLA compiles for (whether
multiply-adds are fused, the vector width) and on jaxlib: digests recorded on one machine do not
hold on another (2026-12-22, a new AMD EPYC host changed all three recorded digests while the old
commits, run there, still equalled today's trainer bit for bit). So a reference is the old commit's
own output on this machine: read from ``RECORDED`` for the machines seen (keyed by ``machine_key``),
else computed by running that commit's trainer, taken from the repository's history with ``git
archive``, in a subprocess (about 10 s a case). A clone without that history cannot compare and says so.

Run as a script (``python tests/agents/old_trainer.py OLD_TREE CASE``) it trains ``CASE`` with the
old tree's code and prints the reference as JSON: what the fallback runs.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import platform
import subprocess
import sys
import tarfile
import tempfile
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

# XLA:CPU splits a program's LLVM code into modules, as many as its kernels allow (32 at most); at the
# test suite's backend optimisation level 0 (tests/conftest.py) whether a kernel's multiply-adds are
# contracted to fused multiply-adds depends on the module it lands in, so adding kernels anywhere
# (agents/outer.py's Adam and RMSProp terms) changes the low bits of unchanged kernels. Programs
# whose bits are compared with an older trainer's are compiled as one module, where they do not.
ONE_MODULE = {"xla_cpu_parallel_codegen_split_count": 1}
# XLA's default level (agents.run's level 'default', how the platform trains unless a program is
# short): there the bits hold whatever the module split.
XLA_DEFAULT = {
    "xla_backend_optimization_level": 3,
    "xla_llvm_disable_expensive_passes": False,
    "xla_cpu_use_fusion_emitters": True,
}


@dataclass(frozen=True)
class Case:
    """One reference run: the old ``commit``, compiled with XLA ``options`` on top of the test
    suite's flags (as ``tests/agents/test_trainer.py`` compiles today's), cartpole TINY (the old
    test module's) rows ``case_rows(rows, BASE)`` x ``seeds`` in one program; ``per_agent``: one
    digest per agent (else one over every agent's parameters)."""

    commit: str
    options: dict
    rows: str
    seeds: tuple[int, ...]
    per_agent: bool


CASES = {
    # before adv_norm and lr_schedule existed (its TINY is today's LEGACY options)
    "legacy-one-module": Case("af453f8", ONE_MODULE, "legacy", (3, 4), False),
    # before the adaptive outer optimizers: outer-LR and Nesterov as the direct update rule
    "outer-one-module": Case("7ccd3b6", ONE_MODULE, "outer", (5, 6, 7, 8), True),
    "outer-default": Case("7ccd3b6", XLA_DEFAULT, "outer", (5, 6, 7, 8), True),
}


def case_rows(kind: str, base: dict) -> list[dict]:
    """A case's hyperparameter rows from the test module's ``BASE``: 'legacy' is BASE and BASE with
    actor_lr 3e-3; 'outer' is the baseline, outer-LR 1.5, outer-Nesterov (0.7, 0.5) and biased init
    (0.5, 0.5)."""
    if kind == "legacy":
        return [dict(base), dict(base, actor_lr=3e-3)]
    return [
        dict(base),
        dict(base, outer_lr=1.5),
        dict(base, outer_lr=0.7, outer_momentum=0.5),
        dict(base, bias_lr=0.5, bias_momentum=0.5),
    ]


def xla_flags(options: dict) -> str:
    """``options`` as XLA_FLAGS (the old suite's conftest adds its own level unless they name one)."""
    return " ".join(
        f"--{k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in options.items()
    )


@dataclass(frozen=True)
class Reference:
    """The old trainer's output: parameters' SHA-256 (per agent, or one), evaluation mean returns
    per segment x agent, final returns per agent."""

    digests: tuple[str, ...]
    evals: tuple[tuple[float, ...], ...]
    finals: tuple[float, ...]

    @staticmethod
    def of(d: dict) -> Reference:
        return Reference(
            tuple(d["digests"]), tuple(tuple(e) for e in d["evals"]), tuple(d["finals"])
        )


_EVALS_OUTER = [[18.25, 29.0, 22.25, 23.25], [19.5, 38.5, 21.0, 31.0], [35.25, 17.25, 22.75, 18.0]]
_FINALS_OUTER = [24.25, 24.875, 27.5, 26.125]
RECORDED: dict[str, dict[str, dict]] = {
    # generated 2026-12-22 with `python tests/agents/old_trainer.py` on trees of af453f8 and 7ccd3b6
    "jaxlib 0.10.2 x86_64 AuthenticAMD family 25 model 1 simd b46c64780874": {
        "legacy-one-module": {
            "digests": ["31808cd481f73b5200cd73df2b95722513ed4563c14360e1603e405270cb27b9"],
            "evals": [[16.25, 26.5], [20.25, 23.0], [17.5, 24.5]],
            "finals": [24.125, 28.75],
        },
        "outer-one-module": {
            "digests": [
                "9700d152cbf8e6de41ed650e6d4c92ad78d95eafa6c1b88eaf13f11cc7fedd41",
                "dbffd91d36b8ebb9ef62d0169bd790856e17e14a3ee12ad50ad72f8b9328cb4f",
                "f26e3a1a0074283c5393a64bbabac3aace173fcd9f2994deeb6f0c8854538690",
                "73ac8ad4ae1750f837f06e1a0889c98c89d3c9cad46596935977f05e2b5ef8a8",
            ],
            "evals": _EVALS_OUTER,
            "finals": _FINALS_OUTER,
        },
        "outer-default": {
            "digests": [
                "5ea41a580c1d729652f57cbe51d956f5fe88179f0ca7262bb4cbeae6c3867331",
                "8e86ba81852dcd4ffa959aa3892364590daa0dde7aeda9cad279cc18c4c58835",
                "0cad5cc86253d504dbd663362cc4f149e51f8831a0cbc06a9ffd2e94d85e935b",
                "cf4c84b7ba24bd329a793e4d2aec57ba1f590dca8b9775fd1b9163a71d70e8ad",
            ],
            "evals": _EVALS_OUTER,
            "finals": _FINALS_OUTER,
        },
    },
    # the same commits' output on the test machine of `make test`'s time budget, generated the same way
    "jaxlib 0.10.2 x86_64 AuthenticAMD family 26 model 2 simd 603f8adfd7f0": {
        "legacy-one-module": {
            "digests": ["976c0086a271ae2a2421677d74c07a8906044c192742585511aa3b58e623a49d"],
            "evals": [[16.25, 26.5], [20.25, 23.0], [17.5, 24.5]],
            "finals": [24.125, 28.75],
        },
        "outer-one-module": {
            "digests": [
                "9d4c727b864c28103b1c8312d6149ab04ab3f001a1011a4b8e46d351e252323d",
                "9f6497f764d72e06bc5006078309f3d63963ed3f3036d2342f62a5f6c903c49f",
                "e08e9c5c1e0a01f776c8a7bbc886dd3cda5fd3c97ab18eb4a843fa80044ec36d",
                "d8593baac0565d05295edc44a14221ac53e02e932f51433abc0f734ed98098f4",
            ],
            "evals": _EVALS_OUTER,
            "finals": _FINALS_OUTER,
        },
        "outer-default": {
            "digests": [
                "14c255cc7c9f0169b345fe8c867451d1cc612b4af0d40d14d6d579dcc40c992a",
                "66db4f31872e211f4b818f54a74da5d2c12c836344ca10497e764ca5e90ec9a1",
                "47e3661c8fa454549a6d5de461381f5f55d5960e228acf7d69d1710875108ca6",
                "80236a24d2341ec95dc4a49e5c6765bd3f1380be385aae394968ad3fb7d729c8",
            ],
            "evals": _EVALS_OUTER,
            "finals": _FINALS_OUTER,
        },
    },
}
"""References seen, per ``machine_key``; others are computed (module docstring)."""


def machine_key() -> str | None:
    """What the low bits depend on: jaxlib's version, the CPU's architecture, vendor, family and
    model, and a hash of its SIMD feature flags (Linux's /proc/cpuinfo); None where unknown."""
    import jaxlib

    try:
        first = Path("/proc/cpuinfo").read_text().split("\n\n")[0]
    except OSError:
        return None
    fields = {
        k.strip(): v.strip() for k, _, v in (line.partition(":") for line in first.splitlines())
    }
    if "flags" not in fields:
        return None
    simd = sorted(
        f
        for f in fields["flags"].split()
        if f.startswith(("avx", "fma", "sse", "ssse", "f16c", "amx"))
    )
    return (
        f"jaxlib {jaxlib.__version__} {platform.machine()} {fields.get('vendor_id', '?')} family "
        f"{fields.get('cpu family', '?')} model {fields.get('model', '?')} simd "
        f"{hashlib.sha256(' '.join(simd).encode()).hexdigest()[:12]}"
    )


def reference(case: str) -> Reference:
    """The old trainer's output for ``case`` (a key of ``CASES``) on this machine: recorded, else
    computed from the commit's tree. Raises LookupError when neither is possible (the reason)."""
    recorded = RECORDED.get(machine_key() or "", {}).get(case)
    if recorded is not None:
        return Reference.of(recorded)
    return _computed(case)


_COMPUTED: dict[str, Reference] = {}


def _computed(case: str) -> Reference:
    if case in _COMPUTED:
        return _COMPUTED[case]
    c = CASES[case]
    with tempfile.TemporaryDirectory(prefix=f"old-trainer-{c.commit}-") as tree:
        archive = subprocess.run(
            [
                "git",
                "-C",
                str(REPO),
                "archive",
                "--format=tar",
                c.commit,
                "agents",
                "studies",
                "tests/__init__.py",
                "tests/conftest.py",
                "tests/agents",
            ],
            capture_output=True,
        )
        if archive.returncode != 0:
            raise LookupError(
                f"no reference recorded for this machine ({machine_key()}) and commit {c.commit} is not "
                f"in this clone's history ({archive.stderr.decode(errors='replace').strip()[:200]})"
            )
        with tarfile.open(fileobj=io.BytesIO(archive.stdout)) as tar:
            tar.extractall(tree, filter="data")
        env = dict(os.environ, XLA_FLAGS=xla_flags(c.options))
        out = subprocess.run(
            [sys.executable, __file__, tree, case],
            capture_output=True,
            text=True,
            env=env,
            cwd=tree,
            timeout=900,
        )
        if out.returncode != 0:
            raise RuntimeError(f"the {c.commit} trainer failed: {out.stderr[-2000:]}")
    _COMPUTED[case] = Reference.of(json.loads(out.stdout.strip().splitlines()[-1]))
    return _COMPUTED[case]


def _run_old(tree: str, case: str) -> dict:
    """Train ``case`` with the old tree's trainer (its own test module's ``run``) under the
    process's XLA_FLAGS; the reference as a dict."""
    sys.path[:] = [tree] + [
        p for p in sys.path if Path(p).resolve() != Path(__file__).resolve().parent
    ]
    import tests.conftest  # noqa: F401 - the old suite's settings (its flags stay out: XLA_FLAGS names a level)

    # isort: split
    import jax
    import numpy as np

    import tests.agents.test_trainer as old

    c = CASES[case]
    rows = case_rows(c.rows, old.BASE)
    state, evs, _, finals = old.run(rows, list(c.seeds))
    trees = (
        [jax.tree.map(lambda x, i=i: x[i], state.params) for i in range(len(rows))]
        if c.per_agent
        else [state.params]
    )
    return {
        "digests": [params_digest(t) for t in trees],
        "evals": [np.asarray(e.mean_return).tolist() for e in evs],
        "finals": np.asarray(finals).tolist(),
    }


def params_digest(params) -> str:
    """SHA-256 of a parameter pytree's leaves' bytes, in leaf order."""
    import jax
    import numpy as np

    h = hashlib.sha256()
    for x in jax.tree.leaves(params):
        h.update(np.ascontiguousarray(np.asarray(x)).tobytes())
    return h.hexdigest()


if __name__ == "__main__":
    print(json.dumps(_run_old(sys.argv[1], sys.argv[2])))
