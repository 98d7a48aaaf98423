"""Shared fixtures: the paper loop and its compiled runs, computed once;
and the golden-text check of the code printers."""

import os
from pathlib import Path

import numpy as np
import pytest

import twomass_ctrl as tm


@pytest.fixture(scope="session")
def paper_loop():
    return tm.smc_loop()


@pytest.fixture(scope="session")
def paper_runs(paper_loop):
    """Compiled-engine runs of the built-in scenarios, by name, each run on
    first use (a scenario no test reads costs no compilation)."""
    class Runs(dict):
        def __missing__(self, name):
            self[name] = tm.simulate(paper_loop, name)
            return self[name]
    return Runs()


#: The golden files of the code printers' texts.
DATA = Path(__file__).parent / "data"


def assert_golden(name, text):
    """``text`` equals the golden file ``tests/data/<name>`` (pydy's way: a
    change of a printer is a diff a reviewer reads). With
    ``TWOMASS_REGENERATE=1`` the file is written from ``text`` first, for
    a change that is meant."""
    path = DATA / name
    if os.environ.get("TWOMASS_REGENERATE"):
        path.write_text(text)
    assert text == path.read_text(), f"{name} changed: see the diff"


def assert_poles_equal(actual, desired, rtol, atol=1e-6):
    """Compare two sets of poles regardless of order.

    Pairs each desired pole with an actual one by minimum total distance
    (so near-equal real parts cannot reorder them), then compares.
    """
    from scipy.optimize import linear_sum_assignment
    actual = np.asarray(actual, dtype=complex).ravel()
    desired = np.asarray(desired, dtype=complex).ravel()
    assert actual.shape == desired.shape, (actual, desired)
    rows, cols = linear_sum_assignment(np.abs(actual[:, None] -
                                              desired[None, :]))
    np.testing.assert_allclose(actual[rows], desired[cols], rtol=rtol,
                               atol=atol)


def pytest_addoption(parser):
    parser.addoption(
        "--repeats", action="store_true",
        help="also run the checks marked 'repeat': long checks that repeat "
             "another at other parameters (the suite's run leaves them out "
             "to keep its time down)")


def pytest_collection_modifyitems(config, items):
    """Start the long checks first; leave the repeats out unless asked.

    With pytest-xdist the long whole-run comparisons and the notebooks then
    run beside the many short tests instead of after them, which keeps the
    suite's wall time near its CPU time divided by the workers.
    """
    if not config.getoption("--repeats"):
        skip = pytest.mark.skip(reason="repeats a check at other parameters;"
                                " run with --repeats")
        for item in items:
            if item.get_closest_marker("repeat"):
                item.add_marker(skip)
    def weight(item):
        if item.get_closest_marker("slow"):
            return 0
        if "test_examples.py" in item.nodeid:
            return 1
        return 2
    items.sort(key=weight)
