"""What a person sees of a run: where output goes (``console``: data on stdout, diagnostics and
progress on stderr, names shown safely) and a sweep's progress as bars or batch-log lines
(``display``). The command line and the Python API (asked for ``progress``) both show it from here.

May import: ``sweeper.execution``, ``sweeper.state``, the top-level modules, ``studies``.
"""
