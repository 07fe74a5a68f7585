import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci", max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile("dev", max_examples=100, deadline=None)
settings.load_profile("ci" if os.environ.get("CI") else "dev")


def pytest_collection_modifyitems(items):
    """The longest tests first (marked long_running), the rest in their order: the workers
    of pytest-xdist start from this order, and one of these started near the end would run
    on alone while the other cores idle."""
    items.sort(key=lambda item: item.get_closest_marker("long_running") is None)


def pytest_xdist_auto_num_workers(config):
    """`-n auto` (pytest-xdist): a worker more than the cores this process may use. Part of
    the suite waits on real time (watchdogs, reply timeouts, programs starting) and the
    extra worker takes the core meanwhile (measured on 2 cores: about 120 s a run with 3
    workers, 132 s with 2)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # no affinity outside Linux
        cores = os.cpu_count() or 1
    return cores + 1
