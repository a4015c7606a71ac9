"""The registry of tasks of one's own environments (``studies.custom_tasks``): what is registered,
what is refused (with one line naming what is allowed), and how task modules are loaded. No
environment is built: the factories here are never called."""

import os
import re
import sys
import textwrap

import pytest

from studies import custom_tasks as C
from studies import tasks as T
from tests.studies.registry import built_in_only


def factory():
    """A factory by name (never called here)."""
    raise AssertionError("not called by registration")


NOT_CALLABLE = 3


@pytest.fixture(autouse=True)
def registry():
    """Every test starts from the built-in registry and leaves it as it found it."""
    with built_in_only():
        yield


def _register(name="mine", **kw):
    args = {"factory": f"{__name__}:factory", "style": "gymnax", "time_limit": 50, **kw}
    return C.register_task(name, **args)


def test_a_registered_task_is_a_task_like_the_built_in_ones():
    spec = _register(
        suite="lab", suite_label="Lab tasks", hidden_size=32, defaults={"gamma": "0.9"}
    )
    assert T.get("mine") is spec and spec.factory == spec.env_id == f"{__name__}:factory"
    assert (spec.suite, spec.source, spec.time_limit, spec.num_layers, spec.hidden_size) == (
        "lab",
        "gymnax",
        50,
        2,
        32,
    )
    assert spec.defaults == {"gamma": 0.9}
    assert T.SUITE_BY_NAME["lab"] == T.SuiteSpec("lab", "Lab tasks", aggregated=False)
    assert "lab" not in T.SUITES  # per task in the report, never in the paper's aggregates
    assert _register(suite="lab", hidden_size=32, defaults={"gamma": 0.9}) == spec  # again: no-op
    with pytest.raises(C.TaskError, match="task 'mine' is registered already \\(factory "):
        _register(time_limit=60)
    with pytest.raises(KeyError, match="unknown task 'other'; allowed: cartpole, .*, maze, mine"):
        T.get("other")


def test_a_callable_factory_is_kept_by_its_importable_name():
    assert _register(factory=factory).factory == f"{__name__}:factory"
    for bad in (lambda: None, print.__call__):
        with pytest.raises(C.TaskError, match="cannot be imported by name; allowed: 'module:attr'"):
            _register("other", factory=bad)


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"name": "cartpole"}, "task 'cartpole' is a built-in task; allowed: a name not among"),
        ({"name": "a/b"}, "task name 'a/b' is not allowed; allowed: lowercase letters"),
        (
            {"style": "gym"},
            "style 'gym' of task 'mine' is not allowed; allowed: gymnax, brax, jumanji",
        ),
        (
            {"time_limit": 0},
            "time_limit 0 of task 'mine' is not allowed; allowed: a positive integer",
        ),
        ({"time_limit": True}, "time_limit True of task 'mine' is not allowed"),
        ({"hidden_size": 10**6}, "task 'mine': hidden_size"),
        ({"suite": "brax"}, "suite 'brax' is a built-in suite"),
        ({"suite": "A B"}, "suite 'A B' is not allowed"),
        (
            {"defaults": {"backend": "spring"}},
            "default 'backend' of task 'mine' is not a hyperparameter of its suite",
        ),
        ({"defaults": {"num_envs": 0}}, "task 'mine': num_envs"),
        (
            {"factory": "nope_module_x:make"},
            "module 'nope_module_x' cannot be imported (ModuleNotFoundError",
        ),
        ({"factory": f"{__name__}:missing"}, f"module '{__name__}' has no attribute 'missing'"),
        (
            {"factory": f"{__name__}:NOT_CALLABLE"},
            "is not callable; allowed: a callable of no arguments",
        ),
        ({"factory": "no_colon"}, "factory 'no_colon' is not 'module:attr'"),
    ],
)
def test_a_bad_task_is_refused_and_nothing_is_registered(kw, message):
    with pytest.raises(C.TaskError, match=re.escape(message)) as e:
        _register(**kw)
    assert "\n" not in str(e.value)
    assert set(T.TASKS) == T.BUILT_IN and set(T.SUITE_BY_NAME) == set(T.SUITE_ORDER)


@pytest.fixture
def task_module(tmp_path, monkeypatch):
    """A module of tasks outside the repository, as a researcher writes one."""
    (tmp_path / "lab_tasks_x.py").write_text(
        textwrap.dedent(
            """
            from studies.custom_tasks import register_task

            def make():
                raise AssertionError("not built here")

            register_task("lab_corridor", make, "brax", 100, suite="lab")
            """
        )
    )
    (tmp_path / "lab_nothing_x.py").write_text("X = 1\n")
    (tmp_path / "lab_broken_x.py").write_text(
        "from studies.custom_tasks import register_task\n"
        "register_task('cartpole', 'lab_broken_x:nope', 'gymnax', 10)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    yield
    for name in ("lab_tasks_x", "lab_nothing_x", "lab_broken_x"):
        sys.modules.pop(name, None)


def test_task_modules_load_once_and_are_named_for_the_processes_started_next(task_module):
    C.use_modules(["lab_tasks_x"])
    assert T.get("lab_corridor").factory == "lab_tasks_x:make"
    assert os.environ[C.ENV_VAR] == "lab_tasks_x"
    C.use_modules(["lab_tasks_x"])  # loaded already: nothing twice
    assert os.environ[C.ENV_VAR] == "lab_tasks_x"


def test_an_unknown_name_loads_the_modules_the_environment_names(task_module, monkeypatch):
    monkeypatch.setenv(C.ENV_VAR, " lab_tasks_x, ")
    assert "lab_corridor" not in T.TASKS
    assert T.get("lab_corridor").suite == "lab"  # a worker process: its coordinator's tasks


@pytest.mark.parametrize(
    "module, message",
    [
        ("nope_module_x", "task module 'nope_module_x' cannot be loaded (ModuleNotFoundError"),
        ("a b", "task module 'a b' is not a module path (e.g. mypkg.tasks)"),
        ("lab_nothing_x", "task module 'lab_nothing_x' registered no task"),
        ("lab_broken_x", "task module 'lab_broken_x': task 'cartpole' is a built-in task"),
    ],
)
def test_a_broken_task_module_is_one_line(task_module, module, message):
    with pytest.raises(C.TaskError, match=re.escape(message)) as e:
        C.load_modules([module])
    assert "\n" not in str(e.value)


def test_a_job_s_task_is_adopted_where_it_is_unknown(task_module):
    spec = T.TaskSpec(
        "far", "lab", "gymnax", "lab_tasks_x:make", 10, 1, 8, factory="lab_tasks_x:make"
    )
    C.adopt(spec)
    assert T.get("far") is spec
    C.adopt(T.get("cartpole"))  # a built-in task: nothing to do
    assert T.get("cartpole").factory == ""
