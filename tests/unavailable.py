"""What a test needs but this machine lacks (a server, a browser, a cluster, git history): a skip
here, a failure under CI (``CI`` set, as ``.ci/run`` does), where it must have been installed."""

from __future__ import annotations

import os
from typing import NoReturn

import pytest


def unavailable(message: str) -> NoReturn:
    """Skip the test with ``message``; fail it instead under CI."""
    if os.environ.get("CI"):
        pytest.fail(message)
    pytest.skip(message)
