"""The command line: the typer app (``app.app``, entry point ``app.main``) and one module per command, each turning arguments into
calls of the wings below and printing what they did (``sweeper.show``: output, progress bars, safe names).

May import: every wing (show, stages, cost, execution, state), the top-level modules, ``studies``,
``db`` and ``analysis``; nothing imports it but the entry point. The Python API (``sweeper.api``)
calls the same work from below it (``stages.training``, ``stages.status``, ``stages.reporting``,
``sweeper.show.display``), never a command.
"""
