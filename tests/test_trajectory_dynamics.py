"""The trajectory's dynamics against closed forms: gravity, a pitch stiffness, an ejector
impulse, the order of each method; the frames and signs; the atmosphere."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cts_core.errors import CtsCoreError
from cts_core.trajectory import (
    METHODS,
    Balance,
    Channel,
    Coefficients,
    Damping,
    Ejector,
    Ends,
    Flight,
    Loads,
    Model,
    ModelPose,
    State,
    Stepper,
    Store,
    coefficients,
    dynamic_pressure_pa,
    flight_at_altitude,
    fly,
    forces,
    model_pose,
    read_loads,
    standard_atmosphere,
)

STORE = Store(
    mass_kg=900.0, pitch_inertia_kg_m2=600.0, reference_area_m2=0.1257, reference_length_m=0.4
)
LEVEL = Flight(mach=0.8, speed_m_s=270.0, dynamic_pressure_pa=38_000.0)
WEIGHTLESS = Flight(mach=0.8, speed_m_s=270.0, dynamic_pressure_pa=38_000.0, gravity_m_s2=0.0)
CARRIAGE = ModelPose(0.0, 0.0, 0.0)
ZERO = Coefficients(0.0, 0.0, 0.0)


def no_aero(_pose):
    return ZERO


def flown(model, method, dt_s, time_s, aerodynamics=no_aero, carriage=CARRIAGE):
    return fly(model, carriage, METHODS[method], dt_s, Ends(time_s=time_s), aerodynamics)


# --- gravity alone ----------------------------------------------------------------------


@pytest.mark.parametrize("method", ["heun", "rk4", "ab2"])
def test_gravity_alone_falls_as_minus_g_t_squared_over_two(method):
    # A constant acceleration is a quadratic: every method of order 2 or more is exact.
    s = flown(Model(STORE, LEVEL, 0.05), method, 0.01, 0.5)
    g = LEVEL.gravity_m_s2
    for state in s.states:
        assert state.z_m == pytest.approx(-0.5 * g * state.t_s**2, abs=1e-12)
        assert state.w_m_s == pytest.approx(-g * state.t_s, abs=1e-12)
        assert state.x_m == 0.0 and state.theta_rad == 0.0
    assert s.last.t_s == pytest.approx(0.5) and len(s.states) == 51


def test_euler_falls_within_its_first_order_error():
    s = flown(Model(STORE, LEVEL, 0.05), "euler", 0.01, 0.5)
    g, h = LEVEL.gravity_m_s2, 0.01
    # Euler's z lags the exact one by g t h / 2 exactly.
    for state in s.states:
        assert state.z_m == pytest.approx(
            -0.5 * g * state.t_s**2 + 0.5 * g * state.t_s * h, abs=1e-12
        )


def test_gravity_follows_the_flight_path_angle():
    climb = Flight(mach=0.8, speed_m_s=270.0, dynamic_pressure_pa=38_000.0, flight_path_deg=30.0)
    s = flown(Model(STORE, climb, 0.05), "rk4", 0.01, 0.3)
    g, t = climb.gravity_m_s2, s.last.t_s
    # Climbing, the free stream's x axis points down the slope: gravity pulls the store aft.
    assert s.last.x_m == pytest.approx(0.5 * g * math.sin(math.radians(30)) * t * t, rel=1e-12)
    assert s.last.z_m == pytest.approx(-0.5 * g * math.cos(math.radians(30)) * t * t, rel=1e-12)


# --- a constant pitch stiffness --------------------------------------------------------


def stiffness(k_per_rad):
    def aerodynamics(pose):
        return Coefficients(0.0, 0.0, -k_per_rad * math.radians(pose.alpha_deg))

    return aerodynamics


def omega(model, k):
    qsl = (
        model.flight.dynamic_pressure_pa
        * model.store.reference_area_m2
        * model.store.reference_length_m
    )
    return math.sqrt(k * qsl / model.store.pitch_inertia_kg_m2)


def zero_crossings(states):
    times = []
    for a, b in itertools.pairwise(states):
        if a.theta_rad > 0 >= b.theta_rad or a.theta_rad < 0 <= b.theta_rad:
            times.append(a.t_s + (b.t_s - a.t_s) * a.theta_rad / (a.theta_rad - b.theta_rad))
    return times


@pytest.mark.parametrize(("method", "dt_s"), [("rk4", 0.002), ("heun", 0.0005), ("ab2", 0.0005)])
def test_a_constant_pitch_stiffness_gives_its_harmonic_period(method, dt_s):
    model = Model(STORE, WEIGHTLESS, 0.05)
    k = 12.0
    expected = 2 * math.pi / omega(model, k)  # about 1 s
    s = flown(model, method, dt_s, 3 * expected, stiffness(k), ModelPose(0.0, 0.0, 2.0))
    crossings = zero_crossings(s.states)
    assert len(crossings) >= 5
    periods = np.diff(crossings[::2])
    assert np.allclose(periods, expected, rtol=2e-5)
    # Nothing but the pitch moves: no force, and the velocity stays zero.
    assert max(abs(st.z_m) for st in s.states) == 0.0


def test_the_amplitude_of_the_pitch_oscillation_is_kept_by_rk4():
    model = Model(STORE, WEIGHTLESS, 0.05)
    s = flown(model, "rk4", 0.002, 3.0, stiffness(12.0), ModelPose(0.0, 0.0, 2.0))
    assert max(abs(st.theta_deg) for st in s.states) == pytest.approx(2.0, rel=1e-6)


# --- an ejector impulse ----------------------------------------------------------------


@pytest.mark.parametrize("method", ["heun", "rk4"])
def test_an_ejector_impulse_gives_the_expected_velocity(method):
    force, moment, tau = 40_000.0, -3_000.0, 0.05
    # A force falling linearly to zero over tau: the impulse is force * tau / 2, integrated
    # exactly by a method that is exact for linear integrands, with tau on a step.
    ejector = Ejector("time", (0.0, tau), (force, 0.0), (moment, 0.0), stroke_m=10.0)
    model = Model(STORE, WEIGHTLESS, 0.05, ejector=ejector)
    s = flown(model, method, 0.005, 0.2)
    assert s.last.w_m_s == pytest.approx(-force * tau / 2 / STORE.mass_kg, rel=1e-12)
    assert s.last.q_rad_s == pytest.approx(moment * tau / 2 / STORE.pitch_inertia_kg_m2, rel=1e-12)
    # After the pulse the store coasts at that velocity.
    after = [st for st in s.states if st.t_s >= tau]
    assert len({round(st.w_m_s, 12) for st in after}) == 1


def test_an_ejector_against_stroke_gives_the_work_energy_velocity():
    force, stroke = 30_000.0, 0.1
    ejector = Ejector("stroke", (0.0, stroke), (force, force), (0.0, 0.0), stroke_m=stroke)
    model = Model(STORE, WEIGHTLESS, 0.05, ejector=ejector)
    expected = -math.sqrt(2 * force * stroke / STORE.mass_kg)
    errors = [abs(flown(model, "rk4", dt, 0.2).last.w_m_s - expected) for dt in (0.002, 0.0005)]
    # The force ends inside a step (a kink), so the error falls at first order; it is small.
    assert errors[1] < errors[0] / 3 and errors[1] < 0.01 * abs(expected)


def test_the_ejector_stops_at_the_end_of_its_stroke_and_of_its_table():
    ejector = Ejector("stroke", (0.0, 0.1), (100.0, 50.0), (10.0, 0.0), stroke_m=0.1)
    assert ejector.load(0.0, 0.05) == (75.0, 5.0)
    assert ejector.load(0.0, 0.1000001) == (0.0, 0.0)
    timed = Ejector("time", (0.0, 0.02), (100.0, 100.0), (0.0, 0.0), stroke_m=0.1)
    assert timed.load(0.01, 0.0) == (100.0, 0.0)
    assert timed.load(0.03, 0.0) == (0.0, 0.0)
    assert timed.load(0.01, 0.2) == (0.0, 0.0)  # the store has left the pistons
    with pytest.raises(CtsCoreError, match="increase"):
        Ejector("time", (0.0, 0.02, 0.01), (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), stroke_m=0.1)


# --- the order of each method -----------------------------------------------------------


@pytest.mark.parametrize("method", sorted(METHODS))
def test_the_error_falls_at_the_methods_order_as_the_step_is_halved(method):
    model = Model(STORE, WEIGHTLESS, 0.05)
    k, theta0, t_end = 12.0, 2.0, 1.0
    w = omega(model, k)
    errors = []
    for dt in (0.01, 0.005, 0.0025):
        s = flown(model, method, dt, t_end, stiffness(k), ModelPose(0.0, 0.0, theta0))
        assert s.last.t_s == pytest.approx(t_end, abs=1e-12)
        # The largest error over the whole oscillation (one end point can sit near a node).
        errors.append(
            max(abs(st.theta_rad - math.radians(theta0) * math.cos(w * st.t_s)) for st in s.states)
        )
    observed = [math.log2(a / b) for a, b in itertools.pairwise(errors)]
    order = METHODS[method].order
    assert all(abs(p - order) < 0.1 for p in observed), observed


def test_each_method_asks_for_as_many_derivatives_as_it_says():
    for name, method in METHODS.items():
        s = flown(Model(STORE, LEVEL, 0.05), name, 0.01, 0.1)
        assert s.evaluations == method.evaluations(10), name


# --- frames and signs -------------------------------------------------------------------


def test_a_positive_normal_force_pushes_up_and_a_positive_axial_force_aft():
    model = Model(STORE, LEVEL, 0.05)
    qs = LEVEL.dynamic_pressure_pa * STORE.reference_area_m2
    level = State(0, 0, 0, 0.0, 0, 0, 0)
    f = forces(model, level, Coefficients(1.0, 0.5, 0.0)).aerodynamic
    assert (f.fx_n, f.fz_n, f.m_nm) == pytest.approx((0.5 * qs, qs, 0.0))
    # Nose up 90 degrees: the nose points up, the up-normal downstream.
    up = State(0, 0, 0, math.pi / 2, 0, 0, 0)
    f = forces(model, up, Coefficients(1.0, 0.5, 0.0)).aerodynamic
    assert (f.fx_n, f.fz_n) == pytest.approx((qs, -0.5 * qs), abs=1e-9)


def test_the_moment_moves_from_the_balance_centre_to_the_centre_of_gravity():
    # The centre of gravity 0.5 m behind P_M: a normal force up at P_M (ahead of it)
    # pitches the nose up.
    store = Store(900.0, 600.0, 0.1257, 0.4, cg_forward_m=-0.5)
    model = Model(store, LEVEL, 0.05)
    qs = LEVEL.dynamic_pressure_pa * store.reference_area_m2
    f = forces(model, State(0, 0, 0, 0.0, 0, 0, 0), Coefficients(1.0, 0.0, 0.0)).aerodynamic
    assert f.m_nm == pytest.approx(0.5 * qs)
    f = forces(model, State(0, 0, 0, 0.0, 0, 0, 0), Coefficients(0.0, 0.0, 1.0)).aerodynamic
    assert f.m_nm == pytest.approx(qs * 0.4)


def test_damping_opposes_the_pitch_rate_and_the_ejector_pushes_down():
    ejector = Ejector("time", (0.0, 1.0), (1000.0, 1000.0), (50.0, 50.0), stroke_m=1.0)
    model = Model(
        STORE, LEVEL, 0.05, ejector=ejector, damping=Damping(cmq_per_rad=-100.0, cnq_per_rad=5.0)
    )
    f = forces(model, State(0, 0, 0, 0.0, 0, 0, 0.5), ZERO)
    q_hat = 0.5 * 0.4 / (2 * 270.0)
    qs = LEVEL.dynamic_pressure_pa * STORE.reference_area_m2
    assert f.damping.m_nm == pytest.approx(-100.0 * q_hat * qs * 0.4)
    assert f.damping.fz_n == pytest.approx(5.0 * q_hat * qs)
    assert (f.ejector.fx_n, f.ejector.fz_n, f.ejector.m_nm) == (0.0, -1000.0, 50.0)
    assert (f.gravity.fx_n, f.gravity.fz_n) == pytest.approx((0.0, -900.0 * 9.80665))


def test_the_state_maps_onto_the_model_frame_with_every_sign_kept():
    store = Store(900.0, 600.0, 0.1257, 0.4, cg_forward_m=-0.2)
    model = Model(store, LEVEL, 0.05)
    carriage = ModelPose(10.0, -2.0, 1.0)
    theta0 = math.radians(1.0)
    # At release: the carriage pose exactly.
    at_rest = model_pose(model, carriage, State(0, 0, 0, theta0, 0, 0, 0))
    assert (at_rest.x_mm, at_rest.y_mm, at_rest.alpha_deg) == pytest.approx((10.0, -2.0, 1.0))
    # 1 m downstream and 2 m down at full scale: 50 mm downstream and 100 mm down at 1:20.
    moved = model_pose(model, carriage, State(0, 1.0, -2.0, theta0, 0, 0, 0))
    assert (moved.x_mm, moved.y_mm, moved.alpha_deg) == pytest.approx((60.0, -102.0, 1.0))
    # Sinking at w < 0, the air comes from below: the incidence exceeds the pitch.
    sinking = model_pose(model, carriage, State(0, 0, 0, theta0, 0, -5.0, 0))
    assert sinking.alpha_deg == pytest.approx(1.0 + math.degrees(math.atan2(5.0, 270.0)))
    # Pitched nose-up about the centre of gravity 0.2 m behind P_M: P_M (ahead) rises.
    pitched = model_pose(model, carriage, State(0, 0, 0, theta0 + math.radians(10), 0, 0, 0))
    rise = 0.2 * (math.sin(theta0 + math.radians(10)) - math.sin(theta0))
    assert pitched.y_mm == pytest.approx(-2.0 + 1000 * 0.05 * rise)
    assert pitched.alpha_deg == pytest.approx(11.0)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(*(st.floats(-2, 2) for _ in range(3))), min_size=1, max_size=30))
def test_replaying_the_coefficients_gives_the_same_state_bit_for_bit(rows):
    model = Model(STORE, LEVEL, 0.05, damping=Damping(-50.0, 3.0))
    taken = [Coefficients(*r) for r in rows]
    first = Stepper(model, CARRIAGE, METHODS["rk4"], 0.002, Ends(time_s=1.0))
    pending = []
    for c in taken:
        pending.append(first.pending)
        first.take(c)
    again = Stepper(model, CARRIAGE, METHODS["rk4"], 0.002, Ends(time_s=1.0))
    again.replay(taken)
    assert again.states == first.states
    assert again.pending == first.pending


def test_a_trajectory_ends_at_its_time_distance_or_pitch():
    model = Model(STORE, LEVEL, 0.05)
    s = fly(model, CARRIAGE, METHODS["rk4"], 0.01, Ends(time_s=2.0, distance_m=1.0), no_aero)
    assert "distance" in s.ended and s.last.distance_m >= 1.0 and s.states[-2].distance_m < 1.0
    pitching = fly(
        Model(STORE, WEIGHTLESS, 0.05),
        CARRIAGE,
        METHODS["rk4"],
        0.01,
        Ends(time_s=2.0, pitch_limit_deg=5.0),
        lambda pose: Coefficients(0.0, 0.0, 0.5),
    )
    assert "pitch" in pitching.ended and abs(pitching.last.theta_deg) > 5.0
    with pytest.raises(CtsCoreError, match="ended"):
        _ = pitching.pending


def test_accept_ends_the_trajectory_at_the_last_pose_accepted():
    model = Model(STORE, LEVEL, 0.05)
    s = fly(
        model,
        CARRIAGE,
        METHODS["heun"],
        0.01,
        Ends(time_s=2.0),
        no_aero,
        accept=lambda pose: "floor" if pose.y_mm < -30 else "",
    )
    assert s.ended == "floor"
    # Every pose it measured was accepted; the one refused was never measured.
    assert all(model_pose(model, CARRIAGE, st).y_mm >= -30 for st in s.states[:-1])


# --- the balance, the air --------------------------------------------------------------


def test_the_balance_channels_are_read_in_their_units_and_signs():
    balance = Balance(
        Channel("N_kN", 1000.0, 1.0), Channel("drag", 1.0, -1.0), Channel("M", 1e-3, -1.0)
    )
    loads = read_loads(balance, {"N_kN": 0.002, "drag": -3.0, "M": 500.0, "other": 1.0})
    assert loads == Loads(2.0, 3.0, -0.5)
    with pytest.raises(CtsCoreError, match="no value 'drag'"):
        read_loads(balance, {"N_kN": 1.0, "M": 1.0})
    c = coefficients(Loads(2.0, 3.0, -0.5), 40_000.0, STORE, 0.05)
    qs = 40_000.0 * STORE.reference_area_m2 * 0.05**2
    assert (c.cn, c.ca, c.cm) == pytest.approx((2.0 / qs, 3.0 / qs, -0.5 / (qs * 0.4 * 0.05)))


def test_the_standard_atmosphere_matches_its_tables():
    sea = standard_atmosphere(0.0)
    assert (sea.pressure_pa, sea.temperature_k) == (101_325.0, 288.15)
    assert sea.density_kg_m3 == pytest.approx(1.2250, abs=1e-4)
    assert sea.speed_of_sound_m_s == pytest.approx(340.294, abs=1e-3)
    assert standard_atmosphere(11_000.0).pressure_pa == pytest.approx(22_632.1, rel=1e-5)
    assert standard_atmosphere(20_000.0).pressure_pa == pytest.approx(5_474.9, rel=1e-4)
    assert standard_atmosphere(32_000.0).pressure_pa == pytest.approx(868.0, rel=1e-3)
    assert standard_atmosphere(5_000.0).temperature_k == pytest.approx(255.65)
    with pytest.raises(CtsCoreError, match="outside"):
        standard_atmosphere(40_000.0)
    f = flight_at_altitude(0.8, 0.0)
    assert f.speed_m_s == pytest.approx(0.8 * 340.294, rel=1e-5)
    assert f.dynamic_pressure_pa == pytest.approx(dynamic_pressure_pa(0.8, 101_325.0))
    assert f.density_kg_m3 == pytest.approx(1.2250, abs=1e-4)
