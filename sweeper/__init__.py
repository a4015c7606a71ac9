"""Orchestration of the sweeps: the CLI, the protocol's stages, how jobs run and what they cost, and
the durable state they share. No JAX here (but ``execution.runner``, which calls ``agents``), no SQL
(that is ``db``).

Wings, each a subpackage, importing only downwards (``tests/test_layers.py`` checks it):

    commands  -> show -> stages -> cost, execution -> state -> studies, db, agents
    (the typer app) (output, progress) (baseline .. finals)  (plan) (jobs, runner)  (storage, leases)

Top-level modules, used by every wing: ``errors`` (the CLI's exit codes), ``config`` (a run's
configuration resolved from ``studies``); and at the commands' level (importing what they may): ``cli``
(the old entry point, kept for installs made before the wings) and ``api`` (the Python API: the
commands' work without the printing, imported from below the commands, never from them).
"""
