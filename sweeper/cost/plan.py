"""What ``sweeper pipeline`` would do, and how long it would take, before anything is trained.

Pure planning (no JAX, no storage): ``plan_pipeline`` counts the agents, env steps and compiled
programs of each stage from the same rules the stages use (``studies.search_space``, the presets,
``sweeper.stages.grids.chunk_size``), and prices them with a ``Calibration`` of this machine. One
job (a program training ``a`` agents of ``T`` steps, ``E`` evaluation episodes each) costs::

    compile (once per distinct program per worker) + a * T / train_rate + a * E * episode_cost

A stage's wall time with K workers is its distinct compiles plus its jobs spread over the K
workers, each job whole. The calibration measures one core; a single worker on a CPU machine uses
every core (``agents._xla``), so it is priced ``cores`` times faster (a linear model), several
workers one core each; compilation does not speed up. Evaluations are priced at an untrained
policy's episode lengths, so agents that survive to the time limit cost more than planned.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from studies import methods as M
from studies import search_space as S
from studies.presets import Preset
from sweeper.execution.calibrations import Calibration
from sweeper.execution.chunks import chunk_size, fitting_units
from sweeper.execution.levels import faster_level

SHAPE_NAMES = ("num_envs", "rollout_length", "num_epochs", "num_minibatches")
FINAL_METHODS = len(M.PROTOCOL_METHODS)  # every method of the protocol has finals (the pipeline's)
STARTUP_SECONDS = (
    8.0  # a command's own start: imports, storage, worker processes, environment build
)
JOB_OVERHEAD_SECONDS = 0.5  # per job: leases, storing the rows, telling Optuna


@dataclass(frozen=True)
class StagePlan:
    """One stage: ``jobs`` compiled-program runs, ``programs`` distinct programs among them."""

    stage: str
    jobs: int
    programs: int
    agents: int
    env_steps: int
    eval_episodes: int
    compile_seconds: float
    train_seconds: float
    eval_seconds: float
    wall_seconds: float
    note: str = ""
    level: str = "default"  # the compile level of its programs (sweeper.execution.levels)


@dataclass(frozen=True)
class PipelinePlan:
    task: str
    preset: str
    workers: int
    trials: int
    freeze_at: int
    final_seeds: int
    timesteps: int
    stages: tuple[StagePlan, ...]
    calibration: Calibration
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def agents(self) -> int:
        return sum(s.agents for s in self.stages)

    @property
    def env_steps(self) -> int:
        return sum(s.env_steps for s in self.stages)

    @property
    def wall_seconds(self) -> float:
        return STARTUP_SECONDS + sum(s.wall_seconds for s in self.stages)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.update(
            agents=self.agents, env_steps=self.env_steps, wall_seconds=round(self.wall_seconds, 1)
        )
        return d


def _episodes(preset: Preset) -> int:
    """Evaluation episodes per agent: the intermediate evaluations and the final one."""
    return preset.num_evals * preset.eval_episodes + preset.final_eval_episodes


def _stage(
    name: str,
    job_agents: list[int],
    programs: int,
    compiles_per_worker: int,
    timesteps: int,
    preset: Preset,
    cal: Calibration,
    workers: int,
    note: str = "",
    speedup: float = 1.0,
    level_setting: str = "auto",
    program_steps: int | None = None,
) -> StagePlan:
    """Price ``job_agents`` (agents per job) on ``workers`` workers, each ``speedup`` times the
    calibrated rate, at the compile level the sweep would use (``level_setting``: auto chooses as
    ``sweeper.execution.levels`` does, for ``program_steps`` env steps per program, by default the whole
    stage's; else that level); jobs are handed out whole."""
    episodes = _episodes(preset)
    # the compile level the sweep chooses for these jobs' program(s) (sweeper.execution.levels)
    steps = program_steps if program_steps is not None else sum(job_agents) * timesteps
    level = (
        faster_level(
            steps / speedup,
            cal.compile_seconds,
            cal.train_rate,
            cal.low_compile_seconds,
            cal.low_train_rate,
        )
        if level_setting == "auto"
        else level_setting
    )
    if level == "low" and cal.low_train_rate <= 0:
        level = "default"  # not measured: priced at the default level
    rate, compile_one = (
        (cal.low_train_rate, cal.low_compile_seconds)
        if level == "low"
        else (cal.train_rate, cal.compile_seconds)
    )
    train = [a * timesteps / (rate * speedup) for a in job_agents]
    evals = [a * episodes * cal.episode_cost / speedup for a in job_agents]
    per_job = sorted((t + e + JOB_OVERHEAD_SECONDS for t, e in zip(train, evals)), reverse=True)
    loads = [0.0] * workers
    for t in per_job:  # longest first onto the least loaded worker, as a pool of workers takes them
        loads[loads.index(min(loads))] += t
    compile_s = compiles_per_worker * compile_one
    return StagePlan(
        stage=name,
        jobs=len(job_agents),
        programs=programs,
        agents=sum(job_agents),
        env_steps=sum(job_agents) * timesteps,
        eval_episodes=sum(job_agents) * episodes,
        compile_seconds=round(programs * compile_one, 1),
        train_seconds=round(sum(train), 1),
        eval_seconds=round(sum(evals), 1),
        wall_seconds=round(compile_s + max(loads), 1),
        note=note,
        level=level,
    )


def _split(points: int, chunk: int, workers: int) -> list[int]:
    """Points per job, as the grid and final stages hand them out (``sweeper.stages.grids.chunk_size``)."""
    sizes, free, slots = [], points, workers
    while free:  # the first wave fills every free worker; later, one worker asks at a time
        take = chunk_size(free, chunk, slots)
        sizes.append(take)
        free -= take
        slots = max(1, slots - 1)
    return sizes


def _devices(cal: Calibration) -> int:
    """The devices the calibration's process saw (``'gpu x8'``: 8), which one worker shards over."""
    tail = cal.device.rsplit("x", 1)[-1]
    return int(tail) if tail.isdigit() else 1


def plan_pipeline(
    task: str,
    preset: Preset,
    sets: dict[str, Any],
    cal: Calibration,
    *,
    trials: int,
    freeze_at: int,
    final_seeds: int,
    chunk: int | None,
    workers: int,
    with_zero: bool = False,
    cores: int = 1,
    level: str = "auto",
    grids: tuple[str, ...] | None = None,
    final_methods: int = FINAL_METHODS,
    coopts: tuple[str, ...] = (),
) -> PipelinePlan:
    """The stages of ``sweeper pipeline --task task`` on ``workers`` workers, priced by ``cal``
    (a one-core CPU calibration: a single worker on ``cores`` cores is that many times faster).
    ``chunk`` None (auto): one point on a CPU, else the grid points whose agents fit a worker's
    devices, by the calibration's bytes per agent and device budget (``sweeper.stages.grids.fitting_units``).
    ``level``: the ``SWEEPER_COMPILE_LEVEL`` the sweep will run with (``sweeper.execution.levels``).
    ``grids``: the grid stages to price (None: the pipeline's, the protocol's; ``grid outer-adam``
    prices its own; ``pipeline --with`` adds the opt-in ones). ``coopts``: co-optimisation studies
    (``--with coopt-M``), each ``trials`` TPE trials priced as the baseline's, after the grids.
    ``final_methods``: the methods whose finals are trained (the protocol's, and ``--with``'s)."""
    timesteps = preset.timesteps_for(task)
    cpu = cal.device.startswith("cpu")
    speedup = float(cores) if workers == 1 and cpu else 1.0
    auto = chunk is None
    if (
        chunk is None
    ):  # as sweeper.execution.runner.capacity chooses: one point per program on a CPU
        chunk = (
            1
            if cpu
            else fitting_units(
                cal.agent_bytes,
                S.SEEDS_PER_TRIAL,
                cal.budget_bytes,
                _devices(cal) if workers == 1 else 1,
            )
        )
    fixed = all(name in sets for name in SHAPE_NAMES)
    stages = []
    if fixed:
        stages.append(
            _stage(
                "baseline",
                [S.SEEDS_PER_TRIAL] * trials,
                1,
                1,
                timesteps,
                preset,
                cal,
                workers,
                "shape settings fixed by --set: every trial shares one program",
                speedup,
                level,
            )
        )
    else:
        per_worker = math.ceil(trials / workers)
        stages.append(
            _stage(
                "baseline",
                [S.SEEDS_PER_TRIAL] * trials,
                trials,
                per_worker,
                timesteps,
                preset,
                cal,
                workers,
                "TPE searches the shapes: up to one program per trial (fewer when "
                "shapes repeat: the compilation cache loads them)",
                speedup,
                level,
                program_steps=S.SEEDS_PER_TRIAL * timesteps,
            )
        )
    # a worker keeps what it compiled for the whole pipeline (and the shapes are the frozen base's):
    # a job of an agent count it has met before reuses that program
    seen: set[int] = {S.SEEDS_PER_TRIAL} if fixed else set()
    jobs: list[tuple[str, list[int], str]] = []
    for method in tuple(M.PROTOCOL_GRIDS) if grids is None else grids:
        points = len(M.GRIDS[method].points(preset.grid_stride, with_zero))
        sizes = [S.SEEDS_PER_TRIAL * n for n in _split(points, chunk, workers)]
        jobs.append((f"{method} grid", sizes, f"{points} points x {S.SEEDS_PER_TRIAL} seeds"))
    agents = final_methods * final_seeds
    jobs.append(
        (
            "finals",
            _split(agents, chunk * S.SEEDS_PER_TRIAL, workers),  # as many agents as a grid chunk
            f"{final_methods} methods x {final_seeds} seeds",
        )
    )
    for name, sizes, note in jobs:
        if name == "finals":
            for study in (
                coopts
            ):  # TPE as the baseline's: with fixed shapes its one program is compiled already
                stages.append(
                    _stage(
                        study,
                        [S.SEEDS_PER_TRIAL] * trials,
                        0 if fixed else trials,
                        0 if fixed else math.ceil(trials / workers),
                        timesteps,
                        preset,
                        cal,
                        workers,
                        "co-optimisation: TPE as the baseline's, base and outer hyperparameters together",
                        speedup,
                        level,
                        program_steps=None if fixed else S.SEEDS_PER_TRIAL * timesteps,
                    )
                )
        new = set(sizes) - seen
        seen |= new
        stages.append(
            _stage(
                name,
                sizes,
                len(new),
                min(len(new), math.ceil(len(sizes) / workers)),
                timesteps,
                preset,
                cal,
                workers,
                note,
                speedup,
                level,
            )
        )
    notes: tuple[str, ...] = (
        "evaluations are priced at an untrained policy's episode lengths; trained agents that reach the "
        f"time limit cost more (up to {preset.final_eval_episodes} final episodes per agent)",
    )
    if auto:
        why = (
            "a CPU trains a batch no faster than its points one after another"
            if cpu
            else f"{cal.agent_bytes / 2**20:.1f} MiB per agent with the task's default shapes; budget "
            f"{cal.budget or 'unknown'} per device; the sweep measures it again on the frozen base's shapes"
        )
        notes += (f"--chunk auto: {chunk} grid point(s) per program ({why})",)
    return PipelinePlan(
        task,
        preset.name,
        workers,
        trials,
        freeze_at,
        final_seeds,
        timesteps,
        tuple(stages),
        cal,
        notes,
    )


def plan_finals(
    task: str,
    preset: Preset,
    cal: Calibration,
    *,
    methods: int,
    final_seeds: int,
    chunk: int | None,
    workers: int,
    cores: int = 1,
    level: str = "auto",
) -> PipelinePlan:
    """The finals alone, ``methods`` x ``final_seeds`` agents of one task that share one program's
    shapes (``sweeper final --hparams paper``: every method at the paper's base row), priced as
    ``plan_pipeline`` prices its finals stage, their program compiled by the stage itself (no
    baseline trial compiled it before). A plan with no trials (``trials``, ``freeze_at`` 0)."""
    timesteps = preset.timesteps_for(task)
    cpu = cal.device.startswith("cpu")
    speedup = float(cores) if workers == 1 and cpu else 1.0
    if (
        chunk is None
    ):  # as sweeper.execution.runner.capacity chooses: a trial's worth per program on a CPU
        chunk = (
            1
            if cpu
            else fitting_units(
                cal.agent_bytes,
                S.SEEDS_PER_TRIAL,
                cal.budget_bytes,
                _devices(cal) if workers == 1 else 1,
            )
        )
    sizes = _split(methods * final_seeds, chunk * S.SEEDS_PER_TRIAL, workers)
    programs = len(set(sizes))
    stage = _stage(
        "finals",
        sizes,
        programs,
        min(programs, math.ceil(len(sizes) / workers)),
        timesteps,
        preset,
        cal,
        workers,
        f"{methods} methods x {final_seeds} seeds, the paper's rows",
        speedup,
        level,
    )
    notes = (
        "evaluations are priced at an untrained policy's episode lengths; trained agents that reach the "
        f"time limit cost more (up to {preset.final_eval_episodes} final episodes per agent)",
    )
    return PipelinePlan(
        task, preset.name, workers, 0, 0, final_seeds, timesteps, (stage,), cal, notes
    )
