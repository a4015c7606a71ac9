"""The command line: the typer app (``app.app``, entry point ``app.main``) and one module per command, each turning arguments into
calls of the wings below and printing what they did (``console``: progress bars, safe names).

May import: every wing (stages, cost, execution, state), the top-level modules, ``studies``,
``db`` and ``analysis``; nothing imports it but the entry point and ``sweeper.api`` (the Python
API, which calls the commands' non-printing functions: ``train.plan_train`` / ``train_agents``,
``status.study_rows``, ``report.make_report``).
"""
