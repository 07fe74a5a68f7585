"""Which clock each backend's times are on (`Driver.time_base`)."""

import math

import pytest
from backends import BACKENDS, RIG, WIRED, start

from drivers.base import Driver
from drivers.status import TimeBase
from drivers.uri import make_driver


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("sim", TimeBase("rig", 1.0)),
        ("sim:10", TimeBase("rig", 10.0)),
        ("sim:inf", TimeBase("rig", math.inf)),
    ],
)
def test_the_in_process_simulator_times_with_the_rig_clock(spec, expected):
    driver = make_driver(spec, RIG)
    assert isinstance(driver, Driver)
    assert driver.time_base == expected
    assert driver.link.time_base == expected


@pytest.mark.parametrize("kind", BACKENDS)
def test_each_backend_reports_its_time_base(kind):
    rigged = start(kind, scale=200.0, home=False)
    try:
        if kind in WIRED:  # the firmware simulator runs 200x, but the host times on the wall
            assert rigged.driver.time_base == TimeBase("host", 1.0)
        else:
            assert rigged.driver.time_base == TimeBase("rig", 200.0)
    finally:
        rigged.close()


def test_serial_and_can_links_time_with_the_host_clock_before_they_open():
    serial = make_driver("serial:/dev/null-not-opened", RIG)
    can = make_driver("can:virtual:cts-time-base-not-opened", RIG)
    assert serial.time_base == can.time_base == TimeBase("host", 1.0)


def test_a_time_base_names_a_known_clock():
    with pytest.raises(ValueError):
        TimeBase("device", 1.0)
    with pytest.raises(ValueError):
        TimeBase("rig", 0.0)
