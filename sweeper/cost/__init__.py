"""What work will cost before it is trained: ``plan`` (agents, env steps, programs and wall time of
a pipeline) and ``calibration`` (measuring this host's cost of a task's program, kept in
``sweeper.execution.calibrations``).

May import: ``sweeper.execution``, ``sweeper.state``, the top-level modules, ``studies``.
"""
