"""Importing one module without its packages' ``__init__`` (``agents/envs/bare_packages.py``), and
the gymnax classes that the adapter imports that way."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from agents.envs.bare_packages import import_module
from tests.sweeper.workers import REPO


def _package(root, name: str) -> None:
    """``name``: an __init__ that imports a heavy submodule and defines VALUE; a light submodule that
    imports its sibling ``base`` the way gymnax's environments do (``from name import base``)."""
    pkg = root / name
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from . import heavy\nVALUE = 42\n")
    (pkg / "heavy.py").write_text("LOADED = True\n")
    (pkg / "base.py").write_text("BASE = 1\n")
    (pkg / "light.py").write_text(f"from {name} import base\nLIGHT = base.BASE + 1\n")


def test_a_module_imports_without_its_package_init_and_the_init_runs_on_first_use(
    tmp_path, monkeypatch
):
    _package(tmp_path, "bare_pkg_a")
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        light = import_module("bare_pkg_a.light", ("bare_pkg_a",))
        assert light.LIGHT == 2
        assert "bare_pkg_a.heavy" not in sys.modules  # the __init__ did not run
        import bare_pkg_a

        assert (
            bare_pkg_a.base.BASE == 1 and "bare_pkg_a.heavy" not in sys.modules
        )  # a submodule: only it
        assert bare_pkg_a.VALUE == 42  # a name of the __init__: it runs now, once
        assert sys.modules["bare_pkg_a.heavy"].LOADED
        with pytest.raises(AttributeError, match="no attribute 'missing'"):
            bare_pkg_a.missing  # noqa: B018
    finally:
        for name in [m for m in sys.modules if m.startswith("bare_pkg_a")]:
            del sys.modules[name]


def test_an_imported_package_is_left_as_it_is(tmp_path, monkeypatch):
    _package(tmp_path, "bare_pkg_b")
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        import bare_pkg_b

        assert import_module("bare_pkg_b.light", ("bare_pkg_b",)).LIGHT == 2
        assert sys.modules["bare_pkg_b"] is bare_pkg_b and bare_pkg_b.VALUE == 42
    finally:
        for name in [m for m in sys.modules if m.startswith("bare_pkg_b")]:
            del sys.modules[name]


@pytest.mark.integration
def test_gymnax_tasks_build_without_its_rendering_imports_and_gymnax_still_works_after():
    """In a fresh process: every gymnax task's environment is built without matplotlib, seaborn or
    pandas, and then ``gymnax.make`` still gives the same classes (the adapter's map is gymnax's)."""
    code = textwrap.dedent("""
        import sys
        from agents.envs import make_env
        from agents.envs.gymnax_env import CLASSES, environment_class
        from studies.tasks import TASKS
        built = sorted(t.env_id for t in TASKS.values() if t.source == "gymnax" and make_env(t, {}))
        assert built == sorted(CLASSES), built
        heavy = [m for m in ("matplotlib", "seaborn", "pandas") if m in sys.modules]
        assert not heavy, heavy
        import gymnax
        for env_id in CLASSES:
            assert type(gymnax.make(env_id)[0]) is environment_class(env_id), env_id
        assert gymnax.environments.Catch.__name__ == "Catch"
        print("ok")
    """)
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


def test_an_unknown_gymnax_id_names_the_allowed_ones():
    from agents.envs.gymnax_env import environment_class

    with pytest.raises(ValueError, match="Breakout-MinAtar"):
        environment_class("Pong-misc")
