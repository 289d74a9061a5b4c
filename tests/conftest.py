"""Shared fixtures: the default pair and the thesis' Table 4.2 cases."""

from __future__ import annotations

import os
import signal

import matplotlib
import pytest

matplotlib.use("Agg")
os.environ.setdefault("GEARCTL_QUIET", "1")

# A suite started in the background of a non-interactive shell (``cmd &``, nohup) inherits SIGINT
# ignored, and so would every gearctl process the Ctrl-C tests start: they would see no Ctrl-C.
# Give this process Python's own handler back; its children then start with the default one.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

import gearctl


@pytest.fixture(scope="session", autouse=True)
def _isolated_cache(tmp_path_factory):
    """Keep the on-disk cache of the test run away from the user's cache."""
    if "GEARCTL_CACHE_DIR" not in os.environ:
        os.environ["GEARCTL_CACHE_DIR"] = str(tmp_path_factory.mktemp("gearctl-cache"))
    yield


@pytest.fixture(scope="session")
def default_pair():
    return gearctl.default_pair()


@pytest.fixture(scope="session", params=[f"table-4.2-case-{i}" for i in range(1, 11)])
def table_case(request):
    return gearctl.get_case(request.param)
