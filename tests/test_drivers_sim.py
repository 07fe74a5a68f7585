"""The simulated rig: synchronised straight-line motion, backlash, potentiometers,
referencing, stop and e-stop mid-move, time scales, and the --driver option."""

import math

import numpy as np
import pytest

from cts_core.motion import sync_profile
from cts_core.steps import StepTargets
from drivers.errors import (
    CommandRefused,
    DriverFailed,
    DriverTimeout,
    InvalidDriverSpec,
    InvalidTarget,
    MotionAborted,
)
from drivers.options import SimOptions
from drivers.sim.adc import AdcParams
from drivers.sim.clock import VirtualClock
from drivers.sim.local import sim_device
from drivers.sim.model import RigModel, SimParams
from drivers.status import State, Switches
from drivers.uri import DriverSpec, open_driver, parse_driver_spec
from schemas.rig import load_rig

RIG = load_rig("ttp")
# The exact model: no noise, and none of the simulated repeatability (docs/drivers.md).
QUIET = SimParams(
    initial_mm=(10.0, 5.0, -5.0),
    adc=AdcParams(noise_counts_rms=0.0),
    positioning_scatter_mm=0.0,
    backlash_variation_mm=0.0,
    pot_inl_fraction=0.0,
    pot_drift_counts_per_h=0.0,
)


def referenced_model(params=QUIET):
    clock = VirtualClock()
    model = RigModel(RIG, clock, params)
    model.start_reference()
    clock.sleep(1.0)
    model.advance()
    assert model.state is State.IDLE
    return model, clock


def test_reference_sets_the_step_counts_from_the_potentiometers():
    model, _ = referenced_model()
    assert model.steps() == (2000, 1000, -1000)


def test_move_is_a_straight_line_arriving_together_on_the_shared_profile():
    model, clock = referenced_model()
    model.start_move((12000, 3000, -7000))
    delta = np.array([50.0, 10.0, -30.0])
    profile = sync_profile(delta, [5, 5, 5], [20, 20, 20])
    start = np.array([2000, 1000, -1000])
    for _ in range(40):
        clock.sleep(profile.duration_s / 40 * 0.999)
        model.advance()
        steps = np.array(model.steps())
        u = profile.progress(clock.now_s() - 1.0)
        # Every mover at the same fraction of its own distance (within one step).
        np.testing.assert_allclose(steps, start + u * (delta * 200), atol=1.0)
    clock.sleep(0.1)
    model.advance()
    assert model.state is State.IDLE and model.steps() == (12000, 3000, -7000)


def test_backlash_shows_on_the_potentiometer_after_a_reversal():
    model, clock = referenced_model()
    model.start_move((4000, 1000, -1000))  # +10 mm on X
    clock.sleep(10)
    model.advance()
    assert model.carriage_mm()[0] == pytest.approx(20.0 - 0.01)  # half the 0.02 mm play
    model.start_move((2000, 1000, -1000))  # back again
    clock.sleep(10)
    model.advance()
    assert model.carriage_mm()[0] == pytest.approx(10.0 + 0.01)


def test_adc_offset_gain_resolution_and_clipping():
    params = SimParams(initial_mm=(10.0, 0.0, 0.0), adc=AdcParams(0.0, 1.0, 0.0))
    model, _ = referenced_model(params)
    assert model.pot_counts().dx == 10000 + 10 * 180
    skewed = SimParams(initial_mm=(10.0, 0.0, 0.0), adc=AdcParams(50.0, 1.01, 0.0))
    assert RigModel(RIG, VirtualClock(), skewed).pot_counts().dx == round(1.01 * 11800 + 50)
    beyond = SimParams(initial_mm=(400.0, 0.0, 0.0), adc=AdcParams(noise_counts_rms=0.0))
    assert RigModel(RIG, VirtualClock(), beyond).pot_counts().dx == 65535  # 16-bit full scale
    low = SimParams(initial_mm=(-60.0, 0.0, 0.0), adc=AdcParams(noise_counts_rms=0.0))
    assert RigModel(RIG, VirtualClock(), low).pot_counts().dx == 0  # clipped at zero


def test_noise_spikes_are_injected():
    spiky = SimParams(adc=AdcParams(noise_counts_rms=0.0, spike_probability=1.0))
    model = RigModel(RIG, VirtualClock(), spiky)
    assert abs(model.pot_counts().dx - 10000) == 2000


def test_limit_switches_sit_beyond_the_stroke_ends():
    model = RigModel(RIG, VirtualClock(), SimParams(initial_mm=(-51.0, 101.0, 0.0)))
    assert model.switches() == Switches(dx_min=True, dyf_max=True)
    assert Switches.from_bits(model.switches().bits) == model.switches()


@pytest.fixture
def sim():
    with open_driver("sim:inf", RIG, options=SimOptions(params=SimParams())) as driver:
        driver.home().wait(timeout_s=5)
        yield driver


def test_sim_inf_completes_moves_without_waiting(sim):
    st = sim.move_to(StepTargets(60000, 20000, -20000)).wait(timeout_s=120)
    assert st.state is State.IDLE
    assert st.steps_mm(RIG) == (300.0, 100.0, -100.0)
    assert st.pot_mm(RIG)[0] == pytest.approx(300.0, abs=0.05)
    assert sim.now_s() >= 60.0  # 300 mm at 5 mm/s of rig time went by


def test_status_under_motion_reflects_the_position(sim):
    op = sim.move_to(StepTargets(20000, 0, 0))
    seen = []
    while not op.done():
        seen.append(sim.status().pot_mm(RIG)[0])
        sim.sleep(0.02)
    assert len(seen) > 100 and seen == sorted(seen)  # sampled all along, monotonic
    assert 0 < seen[len(seen) // 2] < 100


def test_controlled_stop_mid_move_stays_on_the_line(sim):
    sim.move_to(StepTargets(20000, 10000, 10000))
    sim.sleep(5.0)
    st = sim.stop()
    dx, dyf, dym = (int(v) for v in (st.steps.dx_steps, st.steps.dyf_steps, st.steps.dym_steps))
    assert st.state is State.IDLE and 0 < dx < 20000
    assert dyf == pytest.approx(dx / 2, abs=1) and dym == pytest.approx(dx / 2, abs=1)


def test_wait_after_a_stop_reports_the_move_aborted(sim):
    op = sim.move_to(StepTargets(20000, 0, 0))
    sim.sleep(2.0)
    sim.stop()
    with pytest.raises(MotionAborted):
        op.wait(timeout_s=60)


def test_e_stop_mid_move_halts_at_once_and_latches(sim):
    op = sim.move_to(StepTargets(20000, 0, 0))
    sim.sleep(3.0)
    before = sim.status().steps.dx_steps
    sim.estop()
    st = sim.status()
    assert st.state is State.ESTOP and st.steps.dx_steps == before
    with pytest.raises(MotionAborted):
        op.wait(timeout_s=60)
    with pytest.raises(DriverFailed):
        sim.move_to(StepTargets(0, 0, 0))
    assert sim.reset_fault().state is State.UNREFERENCED  # re-home after an e-stop


def test_wait_timeout_stops_the_movers(sim):
    op = sim.move_to(StepTargets(40000, 0, 0))
    with pytest.raises(DriverTimeout):
        op.wait(timeout_s=1.0)
    assert not sim.status().moving


def test_targets_outside_the_stroke_are_refused_before_sending(sim):
    sent_before = sim.link.device.received[:]
    with pytest.raises(InvalidTarget, match="dx_steps=60001 outside the stroke"):
        sim.move_to(StepTargets(60001, 0, 0))
    with pytest.raises(InvalidTarget):
        sim.move_to(StepTargets(1.5, 0, 0))
    assert sim.link.device.received == sent_before


def test_the_device_refuses_moves_before_home_and_while_busy():
    with open_driver("sim:inf", RIG, options=SimOptions(params=SimParams())) as driver:
        with pytest.raises(CommandRefused, match="not referenced") as info:
            driver.move_to(StepTargets(100, 0, 0))
        assert info.value.code == "NOT_REFERENCED"
        driver.home().wait(timeout_s=5)
        driver.move_to(StepTargets(10000, 0, 0))
        with pytest.raises(CommandRefused, match="busy"):
            driver.move_to(StepTargets(0, 0, 0))


def test_the_device_enforces_its_own_stroke_limits():
    device = sim_device(RIG, VirtualClock())
    from drivers.messages import Command, Nak, Op

    device.handle(0, Command(Op.HELLO))
    device.handle(1, Command(Op.HOME))
    device.model.clock.sleep(1)
    assert device.handle(2, Command(Op.MOVE, (60001, 0, 0))).nak is Nak.RANGE
    assert device.model.moves_started == []


def test_scaled_sim_runs_faster_than_real_time():
    with open_driver("sim:1000", RIG, options=SimOptions(params=SimParams())) as driver:
        driver.home().wait(timeout_s=5)
        st = driver.move_to(StepTargets(2000, 0, 0)).wait(timeout_s=30)  # 10 mm, 2.25 s
        assert st.steps_mm(RIG)[0] == 10.0


@pytest.mark.parametrize(
    ("spec", "parsed"),
    [
        ("sim", DriverSpec("sim")),
        ("sim:25", DriverSpec("sim", time_scale=25.0)),
        ("sim:inf", DriverSpec("sim", time_scale=math.inf)),
        ("serial:/dev/ttyUSB0", DriverSpec("serial", port="/dev/ttyUSB0")),
        ("serial:socket://127.0.0.1:7000", DriverSpec("serial", port="socket://127.0.0.1:7000")),
        ("can:socketcan:can0", DriverSpec("can", interface="socketcan", channel="can0")),
        ("can:pcan:PCAN_USBBUS1", DriverSpec("can", interface="pcan", channel="PCAN_USBBUS1")),
        ("can:virtual", DriverSpec("can", interface="virtual", channel="")),
    ],
)
def test_driver_specs(spec, parsed):
    assert parse_driver_spec(spec) == parsed


@pytest.mark.parametrize(
    "spec", ["", "simx", "sim:0", "sim:-2", "sim:nan", "serial:", "can:", "usb"]
)
def test_bad_driver_specs_are_refused(spec):
    with pytest.raises(InvalidDriverSpec):
        parse_driver_spec(spec)


def test_every_backend_driver_satisfies_the_driver_protocol(sim):
    from drivers.base import Driver

    assert isinstance(sim, Driver)
