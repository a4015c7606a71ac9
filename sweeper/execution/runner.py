"""The one module of ``sweeper`` that calls the JAX trainer: RunConfigs in, plain results out.

Agents that share a static configuration (shapes, budget, network, env options) train together
in one compiled program; ``static_key`` decides which ones do. JAX is imported only when something
trains (``train``, ``describe_env``): a sweep coordinator that only plans and stores never loads it.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

from agents.results import AgentResult, BatchResult, Capacity, SegmentProgress
from agents.static import StaticConfig
from studies.custom_tasks import adopt  # a job's registered task, known in a worker process
from sweeper import diagnostics
from sweeper.config import RunConfig, env_options, traced_values
from sweeper.execution.caches import CACHE_ENV_VAR, compile_cache_dir, job_checkpoint_dir
from sweeper.execution.chunks import fitting_units
from sweeper.execution.levels import level_for

__all__ = [
    "AgentResult",
    "BatchResult",
    "Capacity",
    "Devices",
    "SegmentProgress",
    "capacity",
    "compile_cache_dir",
    "configure_devices",
    "describe_env",
    "devices",
    "static_of",
    "train",
    "static_key",
]

_cache_checked = False


_warning_sink: list = [diagnostics.warn]


def warn(text: str) -> None:
    """A warning of the training setup: a ``warning:`` line on the diagnostics channel
    (``sweeper.diagnostics``: stderr for the CLI), or whatever :func:`warnings_to` installed (the Python API: ``warnings.warn``, never a print)."""
    _warning_sink[-1](text)


@contextlib.contextmanager
def warnings_to(sink) -> Iterator[None]:
    """Within the block, the training setup's warnings go to ``sink(text)`` instead of stderr."""
    _warning_sink.append(sink)
    try:
        yield
    finally:
        _warning_sink.pop()


def _ensure_compile_cache() -> None:
    """Turn the persistent cache on once per process (a warning, not an error, if it cannot be)."""
    global _cache_checked
    if _cache_checked:
        return
    _cache_checked = True
    from agents import compile_cache

    path = compile_cache_dir()
    if path is None or compile_cache.enabled_path():
        return
    try:
        compile_cache.enable(path)
    except OSError as e:
        warn(f"compilation cache off ({CACHE_ENV_VAR}={path}: {e.strerror or e})")


def static_of(cfg: RunConfig) -> StaticConfig:
    v = cfg.values
    return StaticConfig(
        num_envs=v["num_envs"],
        rollout_length=v["rollout_length"],
        num_epochs=v["num_epochs"],
        num_minibatches=v["num_minibatches"],
        total_timesteps=cfg.total_timesteps,
        num_evals=cfg.preset.num_evals,
        eval_episodes=cfg.preset.eval_episodes,
        final_eval_episodes=cfg.preset.final_eval_episodes,
        num_layers=v["num_layers"],
        hidden_size=v["hidden_size"],
        adv_norm=v["adv_norm"],
        lr_schedule=v["lr_schedule"],
        tanh_log_prob=v.get("tanh_log_prob", "exact"),
        tanh_entropy=v.get("tanh_entropy", "gaussian"),
        activation=v["activation"],
        kernel_init=v["kernel_init"],
        bias_init=v["bias_init"],
        optimizer=v["optimizer"],
    )


def static_key(cfg: RunConfig) -> tuple:
    """Agents with equal keys can share one compiled program."""
    return (cfg.task.name, static_of(cfg), tuple(sorted(env_options(cfg).items())))


_warned: set[tuple] = set()


def warn_unbounded_values(configs: Sequence[RunConfig]) -> None:
    """Warn once per task and mode on stderr when gamma is 1 and time limits are not terminal.

    With gamma = 1 and truncation 'bootstrap' or 'drop', a policy that never terminates (e.g. a
    hopper that stays healthy) has no finite value: the critic's targets grow without bound.
    """
    for cfg in configs:
        truncation = env_options(cfg).get("truncation", "terminate")
        key = (cfg.task.name, truncation)
        if cfg.values.get("gamma") == 1.0 and truncation != "terminate" and key not in _warned:
            _warned.add(key)
            warn(
                f"{cfg.task.name}: gamma 1.0 with truncation={truncation}: a policy that never terminates "
                "has no finite value (use gamma < 1 or --set truncation=terminate)"
            )


def used_timesteps(cfg: RunConfig) -> int:
    return static_of(cfg).used_timesteps


def compile_level(cfg: RunConfig, agents: int, program_steps: int | None = None) -> str:
    """The compile level of a program of ``agents`` agents of ``cfg`` (``sweeper.execution.levels``) that
    trains ``program_steps`` env steps in all (None: one call's, ``agents`` x the budget), in this
    process: on a CPU its XLA devices (one per core) train side by side, each as fast as the
    one-core calibration."""

    from agents import _xla  # noqa: F401  (configures the CPU client before JAX starts)

    # isort: split
    import jax

    devices = jax.local_devices()
    speedup = len(devices) if devices[0].platform == "cpu" else 1
    steps = program_steps if program_steps is not None else agents * used_timesteps(cfg)
    return level_for(cfg.task.name, steps, speedup)


def train(
    configs: Sequence[RunConfig],
    seeds: Sequence[int],
    on_segment: Callable[[SegmentProgress], None] | None = None,
    checkpoint_path: str | None = None,
    level: str | None = None,
    program_steps: int | None = None,
) -> BatchResult:
    """Train agent i with ``configs[i]`` and ``seeds[i]`` in one program (all must share static_key),
    compiled at ``level`` (None: ``compile_level`` for the ``program_steps`` env steps that the
    program trains in all, by default this call's). Without a ``checkpoint_path``, one under
    ``SWEEPER_JOB_CHECKPOINTS`` where that is set (``job_checkpoint``), removed once trained."""
    keys = {static_key(c) for c in configs}
    if len(keys) != 1:
        raise ValueError(
            "train() needs configurations that share one static config; group them first"
        )
    cfg = configs[0]
    adopt(cfg.task)
    warn_unbounded_values(configs)
    _ensure_compile_cache()
    from agents.run import train_batch

    own: str | None = None  # the checkpoint this call names, and so removes once trained
    if checkpoint_path is None and job_checkpoint_dir() is not None:
        own = job_checkpoint(configs, seeds)
    path = checkpoint_path if own is None else own
    result = train_batch(
        cfg.task.name,
        static_of(cfg),
        [traced_values(c.values) for c in configs],
        list(seeds),
        env_options(cfg),
        on_segment,
        path,
        level or compile_level(cfg, len(seeds), program_steps),
    )
    if own is not None:
        with contextlib.suppress(OSError):
            os.remove(own)
    return result


def job_checkpoint(configs: Sequence[RunConfig], seeds: Sequence[int]) -> str:
    """The checkpoint file of a job under ``SWEEPER_JOB_CHECKPOINTS``: named by everything that
    decides its training (each agent's configuration and seed, in order, its static key, and the
    trainer's code and libraries: ``agents.program_store.fingerprint``), so that only the same job
    resumes from it."""
    from agents.program_store import fingerprint

    what = json.dumps(
        [
            fingerprint(),
            repr(static_key(configs[0])),
            [[c.task.name, c.method, c.hyperparameters()] for c in configs],
            [int(s) for s in seeds],
        ],
        sort_keys=True,
        default=str,
    )
    root = job_checkpoint_dir() or "."
    os.makedirs(root, exist_ok=True)
    return os.path.join(root, hashlib.sha256(what.encode()).hexdigest()[:32] + ".ckpt.npz")


def prepare(configs: Sequence[RunConfig], agents: int, program_steps: int | None = None) -> float:
    """Compile the program that ``train(configs, seeds, program_steps=...)`` with ``agents`` seeds
    will run, without training (``agents.run.prepare``): the compile seconds."""
    cfg = configs[0]
    adopt(cfg.task)
    _ensure_compile_cache()
    from agents.run import prepare as prepare_programs

    return prepare_programs(
        cfg.task.name,
        static_of(cfg),
        agents,
        env_options(cfg),
        compile_level(cfg, agents, program_steps),
    )


def capacity(cfg: RunConfig, agents_per_unit: int) -> Capacity:
    """How many units of ``agents_per_unit`` agents of ``cfg``'s static config one program should
    train on this process's devices. On an accelerator, the most whose agents fit the device
    budget (``agents.memory``; ``sweeper.execution.chunks.fitting_units``): there a batch trains about as fast
    as its slowest agent. On a CPU, one: a batch trains no faster than its agents one after another
    (``benchmarks/README.md``, "Grids": chunks of 1 to 40 points within noise of each other), and
    one unit of a grid or of finals is a baseline trial's agents, whose program is compiled already.
    Compiles (or loads) the one-unit program, whose memory analysis gives the bytes per agent."""
    adopt(cfg.task)
    _ensure_compile_cache()
    from agents.run import agent_bytes, device_budget

    per_agent = agent_bytes(
        cfg.task.name,
        static_of(cfg),
        agents_per_unit,
        env_options(cfg),
        compile_level(cfg, agents_per_unit),
    )
    budget = device_budget()
    units = (
        1
        if budget.platform == "cpu"
        else fitting_units(per_agent, agents_per_unit, budget.bytes_per_device, budget.devices)
    )
    return Capacity(units, agents_per_unit, per_agent, budget)


@dataclass(frozen=True)
class Devices:
    """The XLA devices this process trains on: ``count`` local devices of ``platform`` ('cpu' |
    'gpu' | 'tpu'), over which a program shards its agents, against the ``wanted`` ones: on a CPU
    the host devices ``agents._xla`` sets up before JAX starts (one per usable core unless
    ``SWEEPER_XLA_CPU_DEVICES`` or ``XLA_FLAGS`` say otherwise), elsewhere ``count``. Fewer than
    wanted: JAX started before ``agents._xla`` could set it up."""

    platform: str
    count: int
    wanted: int


def configure_devices() -> None:
    """Set up this process's XLA:CPU devices now, for JAX to use when it starts (``agents._xla``;
    no effect where JAX has started already). ``ValueError``: a bad ``SWEEPER_XLA_CPU_DEVICES``."""
    from agents import _xla  # noqa: F401  (configures the CPU client before JAX starts)


def devices() -> Devices:
    """Start JAX (with ``configure_devices``'s setup, unless it started already) and say which
    devices it has."""
    from agents import _xla

    # isort: split
    import jax

    local = jax.local_devices()
    platform = local[0].platform
    return Devices(platform, len(local), _xla.cpu_devices() if platform == "cpu" else len(local))


def describe_env(task: str, env_options: dict | None = None) -> dict:
    """Observation and action shapes of a task's environment, as plain data (builds it: JAX)."""
    from agents.run import describe_env as describe

    return describe(task, env_options)


def calibrate(cfg: RunConfig, agents: int = 4) -> dict:
    """Train ``agents`` agents of ``cfg`` once at each compile level and time it: compile seconds,
    training env steps per second (all agents, evaluations excluded), seconds per agent-episode of
    evaluation, and the bytes per agent against the device budget (``capacity``)."""
    result = train([cfg] * agents, list(range(agents)), level="default")
    low = train([cfg] * agents, list(range(agents)), level="low")
    import jax

    def train_rate(
        r: BatchResult,
    ) -> float:  # env steps per second of all agents, evaluations excluded
        return agents * r.total_timesteps / max(r.train_seconds - r.eval_seconds, 1e-9)

    episodes = cfg.preset.num_evals * cfg.preset.eval_episodes + cfg.preset.final_eval_episodes
    memory = capacity(cfg, agents)
    return {
        "low_compile_seconds": low.compile_seconds,
        "low_train_rate": train_rate(low),
        "agent_bytes": memory.agent_bytes,
        "budget_bytes": memory.budget.bytes_per_device,
        "budget": memory.budget.source,
        "compile_seconds": result.compile_seconds,
        "train_rate": train_rate(result),
        "episode_cost": result.eval_seconds / (agents * episodes),
        "agents": agents,
        "timesteps": result.total_timesteps,
        "device": f"{jax.devices()[0].platform} x{len(jax.local_devices())}",
    }
