"""The task of ``beacon.py``'s environment: importing this module registers it.

    PYTHONPATH=. sweeper --tasks-from examples.own_env.tasks tasks

The factory is named as ``module:attr`` so that every process of a sweep (its workers too) can
import it; the observation and action shapes are read from the env itself.
"""

from sweeper.api import register_task

register_task(
    "beacon",
    "examples.own_env.beacon:make",
    "gymnax",  # the style of the env the factory returns: gymnax | brax | jumanji
    time_limit=50,  # episodes are truncated here
    suite="own",
    suite_label="My environments",
    num_layers=2,
    hidden_size=64,
    defaults={"num_envs": 16, "rollout_length": 32, "actor_lr": 1e-3, "critic_lr": 1e-3},
    note="an example of one's own environment (examples/own_env)",
)
