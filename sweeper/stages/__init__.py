"""The protocol's stages: the baseline TPE sweep, the freeze, the outer grids, the finals, the crash
recovery they share (``settle``), and ``protocol``, which chains them for one command (a worker's
session on the storage, the executor that trains); and the work of the commands beside the sweeps,
without printing (``training``, ``status``, ``reporting``), which the CLI and the Python API share.

May import: ``sweeper.execution``, ``sweeper.state``, the top-level modules, ``studies``, ``db``.
"""
