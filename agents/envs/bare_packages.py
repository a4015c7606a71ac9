"""Import one module of a library without running the ``__init__`` of the packages above it.

gymnax's package ``__init__`` imports every environment it has, and two of them (bsuite's Catch,
misc's Pong) import matplotlib, seaborn, scipy.stats and pandas to render: seconds of CPU at the
start of every training process (``python -X importtime -c "import gymnax"``), for five classes
that need none of it. :func:`import_module` puts *bare* packages in ``sys.modules`` instead: module
objects with the real ``__path__``, so that their submodules import as usual, whose real
``__init__`` runs the first time a name they do not have is asked for (PEP 562 ``__getattr__``).
So a later ``import gymnax; gymnax.make(...)`` in the same process still gets the whole package.

Pure Python (no JAX).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import threading
import types

_lock = threading.RLock()


def _bare(name: str) -> types.ModuleType:
    """The bare package ``name`` (its parent must be in ``sys.modules``): found, not executed."""
    spec = importlib.util.find_spec(name)
    if spec is None or spec.submodule_search_locations is None:
        raise ModuleNotFoundError(f"no package named {name!r}", name=name)
    module = importlib.util.module_from_spec(spec)
    loading = False

    def __getattr__(attr: str) -> object:
        """Run the package's real ``__init__`` once, then answer from it."""
        nonlocal loading
        with _lock:
            if attr.startswith("__") or loading or not module.__dict__.get("__bare__"):
                raise AttributeError(f"module {name!r} has no attribute {attr!r}")
            if importlib.util.find_spec(f"{name}.{attr}") is not None:  # a submodule: only it
                return importlib.import_module(f"{name}.{attr}")
            loading = True  # a name asked for while the __init__ runs is a submodule to import
            try:
                spec.loader.exec_module(module)  # type: ignore[union-attr]
            finally:
                loading = False
            module.__dict__["__bare__"] = False
        try:
            return module.__dict__[attr]
        except KeyError:
            raise AttributeError(f"module {name!r} has no attribute {attr!r}") from None

    module.__getattr__ = __getattr__  # type: ignore[method-assign]
    module.__dict__["__bare__"] = True
    return module


def import_module(module: str, bare: tuple[str, ...]) -> types.ModuleType:
    """Import ``module`` with each package of ``bare`` (outermost first, each the parent of the next,
    all above ``module``) bare unless it is imported already."""
    with _lock:
        for name in bare:
            if name in sys.modules:
                continue
            package = _bare(name)
            sys.modules[name] = package
            parent, _, child = name.rpartition(".")
            if parent:
                setattr(sys.modules[parent], child, package)
        return importlib.import_module(module)
