"""What work will cost before it is trained: ``plan`` (agents, env steps, programs and wall time of
a pipeline), ``calibration`` (measuring this host's cost of a task's program, kept in
``sweeper.execution.calibrations``) and ``budget`` (a sweep command's remaining work, priced so
that nothing over an hour starts unasked).

May import: ``sweeper.execution``, ``sweeper.state``, the top-level modules, ``studies``.
"""
