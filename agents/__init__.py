"""Pure-JAX agents: environment adapters, networks, losses, the outer optimizer, the trainer.

Importing the package imports no JAX: ``agents.static`` (shapes and budgets) and ``agents.results``
(what training returns) are plain Python, so the sweep coordinator, which only plans and stores,
starts without JAX. Every module that uses JAX imports ``agents._xla`` first, which creates this
process's XLA:CPU client pinned to one core (see that module for why).
"""
