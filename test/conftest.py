"""Suite-wide pytest configuration: the hypothesis profiles of the property-based tests (issue 11).

``@pytest.mark.slow`` tests (minutes of twin runs) are skipped unless ``--runslow`` is given. The
longest files of the default run are collected first (``SLOW_FILES_FIRST``).

``ci`` (the default): a fixed, CI-sized budget, derandomized so that every run of .ci/run draws the
same examples (a failure reproduces). ``dev``: more examples, random, for a local hunt:
``HYPOTHESIS_PROFILE=dev python -m pytest test/test_properties*.py``.

The standard runs (the open-loop trips, the closed-loop round trips) are session fixtures of the
plugin ``fixtures_runs.py``: each runs once per session, for every file that needs it.
"""
import os

import pytest

pytest_plugins = ["fixtures_runs"]

try:
    from hypothesis import HealthCheck, settings
except ImportError:          # the property tests importorskip hypothesis
    settings = None

if settings is not None:
    settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True,
                              print_blob=True,
                              suppress_health_check=[HealthCheck.too_slow,
                                                     HealthCheck.function_scoped_fixture])
    settings.register_profile("dev", max_examples=1000, deadline=None,
                              suppress_health_check=[HealthCheck.too_slow])
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False,
                     help="also run the tests marked slow")


#: the files whose tests take longest (the README's lines, the browser pages, the calibration
#: fits, seconds to tens of seconds each): collected first, so that pytest-xdist hands them out at
#: the start and no worker is left running one of them while the other has finished
SLOW_FILES_FIRST = ("test_readme_using_it.py", "test_views_synoptic.py",
                    "test_field_calibration.py", "test_field_calibration_trust.py")


def pytest_collection_modifyitems(config, items):
    first = {name: i for i, name in enumerate(SLOW_FILES_FIRST)}
    items.sort(key=lambda item: first.get(item.path.name, len(first)))   # stable: files' own order
    if config.getoption("--runslow"):
        return
    import pytest
    skip = pytest.mark.skip(reason="slow: give --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def saved_figures(monkeypatch):
    """The matplotlib Figures saved during the test, in order (``Figure.savefig`` still writes):
    for tests that read a plot's axes, labels and legends instead of its pixels."""
    from matplotlib.figure import Figure
    saved = []
    real_savefig = Figure.savefig

    def keep(fig, *a, **kw):
        saved.append(fig)
        return real_savefig(fig, *a, **kw)
    monkeypatch.setattr(Figure, "savefig", keep)
    return saved
