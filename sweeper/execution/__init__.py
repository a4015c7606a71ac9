"""How work runs: jobs and the loop that drives a stage's jobs to the end (``jobs``), the in-process
and pooled executors (``jobs``, ``pool``), the runner that calls the JAX trainer (``runner``, the
only module of ``sweeper`` that does), the compile level of a program (``levels``, from this host's
``calibrations``), how many units a program or a job takes (``chunks``) and the caches' places.

May import: ``sweeper.state``, the top-level modules, ``studies``, ``db``, ``agents``.
"""
