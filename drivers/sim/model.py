"""The physical model of a CTS: three movers on step motors, potentiometers, switches.

Motion is evaluated lazily from the clock: a status read computes where the
movers are now (cheap, so 50-100 Hz polling reflects the position under
motion) and `advance()` applies every event whose time has come (faults,
arrival) at the exact time it happened, whatever the polling rate.

Each mover's nut follows its step count (`nut_mm = steps / steps_per_mm +
offset_mm`); the carriage, which the potentiometer reads and the switches
see, follows the nut through a backlash dead band. A stalled mover's nut stops
while its step count runs on, which is how the firmware detects the stall.

Repeatability is real, and seeded (`SimParams.seed`): every move ends with the
carriage of each mover that moved off by a normal scatter
(`positioning_scatter_mm`), the dead band differs a little from one approach
to the next (`backlash_variation_mm`), and the potentiometers have noise
(`AdcParams.noise_counts_rms`), an integral nonlinearity (`pot_inl_fraction`)
and a slow drift (`pot_drift_counts_per_h`). The defaults are docs/drivers.md's
"Simulated repeatability"; zero turns each off.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from cts_core.kinematics import Movers3
from cts_core.motion import sync_profile
from cts_core.rig import AXIS_NAMES, AxisConfig, Rig

from ..status import SWITCH_NAMES, Fault, PotCounts, State, Switches
from .adc import Adc, AdcParams
from .clock import Clock
from .faults import StallAt, SwitchAt
from .timing import Timing
from .truth import PotTransfer, PotTruth, SimTruth

_NO_SWITCHES = Switches()  # frozen: one value for the usual answer


@dataclass(frozen=True)
class SimParams:
    """Simulator-only parameters; everything else comes from the rig file."""

    switch_margin_mm: float = 1.0  # limit switches this far beyond each stroke end
    stall_tolerance_mm: float = 0.25  # |nut - step count| beyond this is a stall (> backlash)
    reference_samples: int = 32  # potentiometer samples whose median references a mover
    sample_period_s: float = 0.001  # ADC sample period
    initial_mm: Movers3 = (0.0, 0.0, 0.0)  # carriages at power-up
    adc: AdcParams = field(default_factory=AdcParams)
    seed: int = 0
    # How the rig really is where it differs from the rig file (drivers/sim/truth.py);
    # None: exactly the rig file.
    truth: SimTruth | None = None
    # Repeatability (docs/drivers.md): a few micrometres, as a good lead-screw mover has.
    positioning_scatter_mm: float = 0.002  # sigma of where a carriage ends a move, per axis
    backlash_variation_mm: float = 0.002  # sigma of the dead band, drawn at every move
    pot_inl_fraction: float = 1e-5  # peak INL over the stroke, fraction of its span (no truth)
    pot_drift_counts_per_h: float = 0.5  # potentiometer offset drift with the rig's time

    def __post_init__(self) -> None:
        for name in (
            "positioning_scatter_mm",
            "backlash_variation_mm",
            "pot_inl_fraction",
            "pot_drift_counts_per_h",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"SimParams.{name} must be a finite number >= 0, got {value!r}")


@dataclass
class _Event:
    u: float
    kind: str  # "stall_begin", "stall", "limit", "presence"
    axis: int | None
    switch: str | None = None


@dataclass
class _Move:
    start_steps: np.ndarray
    target_steps: np.ndarray
    start_nut_mm: np.ndarray
    start_carriage_mm: np.ndarray
    timing: Timing
    events: list[_Event]
    half_backlash: np.ndarray
    end_state: State = State.IDLE
    end_fault: Fault = Fault.NONE
    stalled_at: dict[int, float] = field(default_factory=dict)


class RigModel:
    """The simulated rig. Not thread-safe by itself: the firmware (`DeviceCore`) locks it."""

    def __init__(self, rig: Rig, clock: Clock, params: SimParams | None = None) -> None:
        self.rig = rig
        self.clock = clock
        self.params = params = params or SimParams()
        axes = list(rig.axes)
        self.steps_per_mm = np.array([a.steps_per_mm for a in axes])
        self._vmax = np.array(rig.speed_limits_mm_s)
        self._amax = np.array(rig.accel_limits_mm_s2)
        truth = params.truth
        backlash = [a.backlash_mm for a in axes] if truth is None else truth.true_backlash_mm(rig)
        self._half_backlash = np.array(backlash) / 2.0
        self.switch_min_mm = np.array([a.stroke_mm.min for a in axes]) - params.switch_margin_mm
        self.switch_max_mm = np.array([a.stroke_mm.max for a in axes]) + params.switch_margin_mm
        if truth is None:
            self._adcs = [_adc(None, a, params, i) for i, a in enumerate(axes)]
        else:
            # The truth's potentiometers are the base rig's (its file as it was before any
            # calibration); the referencing below reads them with `rig`'s calibration.
            built = list(truth.physical(rig).axes)
            self._adcs = [_adc(truth, a, params, i) for i, a in enumerate(built)]
        self._rng = np.random.default_rng([params.seed, 14])  # the mechanics' own stream
        initial = np.array(params.initial_mm, dtype=np.float64)
        # At rest: step counts (whole), nut offsets, carriages.
        self._steps = np.zeros(3)
        self._offset_mm = initial.copy()
        self._carriage_mm = initial.copy()
        self.state = State.UNREFERENCED
        self.fault = Fault.NONE
        self.fault_axis: str | None = None
        self.presence = False  # the presence sensor, settable by a test or operator
        self._forced: set[str] = set()  # switches tripped by fault injection, until reset
        self._armed: list[StallAt | SwitchAt] = []
        self._move: _Move | None = None
        self._move_t0_s: float | None = None  # when the last move started, rig time
        self._move_end_s: float | None = None  # when it ended (None: still moving)
        self._reference_end_s: float | None = None
        self.moves_started: list[tuple[int, int, int]] = []  # every move ever started

    # --- fault injection ---------------------------------------------------------------

    def inject(self, fault: StallAt | SwitchAt) -> None:
        """Arm a motion fault for the next move."""
        if isinstance(fault, StallAt) and fault.axis not in AXIS_NAMES:
            raise ValueError(f"unknown axis {fault.axis!r}")
        if isinstance(fault, SwitchAt) and fault.switch not in SWITCH_NAMES:
            raise ValueError(f"unknown switch {fault.switch!r}")
        self._armed.append(fault)

    # --- the line of the current move --------------------------------------------------

    def _nut_at(self, move: _Move, u: float) -> np.ndarray:
        delta_mm = (move.target_steps - move.start_steps) / self.steps_per_mm
        nut: np.ndarray = move.start_nut_mm + u * delta_mm
        for axis, u_stall in move.stalled_at.items():
            if u > u_stall:
                nut[axis] = move.start_nut_mm[axis] + u_stall * delta_mm[axis]
        return nut

    def _carriage_at(self, move: _Move, u: float) -> np.ndarray:
        nut = self._nut_at(move, u)
        direction = np.sign(move.target_steps - move.start_steps)
        c0 = move.start_carriage_mm
        pushed = nut - direction * move.half_backlash
        return np.where(
            direction > 0,
            np.maximum(c0, pushed),
            np.where(direction < 0, np.minimum(c0, pushed), c0),
        )

    def _steps_at(self, move: _Move, u: float) -> np.ndarray:
        # Whole steps issued so far: truncated towards the start.
        steps: np.ndarray = move.start_steps + np.trunc(u * (move.target_steps - move.start_steps))
        return steps

    def _events_for(self, move: _Move) -> list[_Event]:
        delta_mm = (move.target_steps - move.start_steps) / self.steps_per_mm
        events: list[_Event] = []
        for armed in self._armed:
            if isinstance(armed, StallAt):
                axis = AXIS_NAMES.index(armed.axis)
                if abs(delta_mm[axis]) > 0:
                    events.append(_Event(armed.at_progress, "stall_begin", axis))
                    tol = self.params.stall_tolerance_mm / abs(delta_mm[axis])
                    events.append(_Event(armed.at_progress + tol, "stall", axis))
            else:
                name = None if armed.switch == "presence" else armed.switch.split("_")[0]
                kind = "presence" if name is None else "limit"
                index = None if name is None else AXIS_NAMES.index(name)
                events.append(_Event(armed.at_progress, kind, index, armed.switch))
        self._armed.clear()
        # A carriage that would reach a switch (a wrong reference, a rig file off).
        for axis in range(3):
            d = delta_mm[axis]
            if d == 0:
                continue
            switch_mm = self.switch_max_mm[axis] if d > 0 else self.switch_min_mm[axis]
            nut_needed = switch_mm + np.sign(d) * move.half_backlash[axis]
            u = (nut_needed - move.start_nut_mm[axis]) / d
            if 0.0 <= u <= 1.0:
                name = f"{AXIS_NAMES[axis]}_{'max' if d > 0 else 'min'}"
                events.append(_Event(float(u), "limit", axis, name))
        return sorted(events, key=lambda e: e.u)

    # --- commands (the firmware checks preconditions first) ----------------------------

    def start_move(self, target_steps: tuple[int, int, int]) -> None:
        now = self.clock.now_s()
        target = np.array(target_steps, dtype=np.float64)
        delta_mm = (target - self._steps) / self.steps_per_mm
        profile = sync_profile(delta_mm, self._vmax, self._amax)
        variation = self.params.backlash_variation_mm
        half = self._half_backlash
        if variation > 0:  # this approach's dead band
            half = np.maximum(half + self._rng.normal(0.0, variation / 2.0, 3), 0.0)
        move = _Move(
            start_steps=self._steps.copy(),
            target_steps=target,
            start_nut_mm=self._steps / self.steps_per_mm + self._offset_mm,
            start_carriage_mm=self._carriage_mm.copy(),
            timing=Timing(t0_s=now, u0=0.0, profile=profile),
            events=[],
            half_backlash=half,
        )
        move.events = self._events_for(move)
        self._move = move
        self._move_t0_s, self._move_end_s = now, None
        self.state = State.MOVING
        dx, dyf, dym = target_steps
        self.moves_started.append((int(dx), int(dyf), int(dym)))
        self.advance()

    def stop(self, fault: Fault = Fault.NONE) -> None:
        """Controlled stop along the path; ends in IDLE, or in FAULT when `fault` is given."""
        self.advance()
        move = self._move
        if move is None:
            if fault is not Fault.NONE:
                self._enter_fault(fault, None, State.FAULT)
            return
        move.timing = move.timing.stop_ramp(self.clock.now_s())
        move.end_state = State.FAULT if fault is not Fault.NONE else State.IDLE
        move.end_fault = fault
        self.state = State.STOPPING
        self.advance()

    def halt(self, fault: Fault, axis: str | None = None, state: State = State.FAULT) -> None:
        """Stop every motor pulse now (e-stop, switch, stall)."""
        self.advance()
        if self._move is not None:
            now = self.clock.now_s()
            self._settle(self._move, self._move.timing.u_at(now), now)
        self._enter_fault(fault, axis, state)

    def start_reference(self) -> None:
        self.state = State.REFERENCING
        p = self.params
        self._reference_end_s = self.clock.now_s() + p.reference_samples * p.sample_period_s
        self.advance()

    def clear_fault(self) -> None:
        """Back to IDLE, or to UNREFERENCED when the step counts can no longer be trusted."""
        lost_reference = self.fault in (Fault.STALL, Fault.ESTOP)
        self._forced.clear()
        self.fault, self.fault_axis = Fault.NONE, None
        self.state = State.UNREFERENCED if lost_reference else State.IDLE

    # --- time ----------------------------------------------------------------------------

    def advance(self) -> None:
        """Apply everything that happened up to now."""
        now = self.clock.now_s()
        if self.state is State.REFERENCING and self._reference_end_s is not None:
            if now >= self._reference_end_s:
                self._finish_reference()
        move = self._move
        if move is None:
            return
        for event in list(move.events):
            t_event = move.timing.t_at(event.u)
            if t_event is None or t_event > now:
                break
            move.events.remove(event)
            if event.kind == "stall_begin" and event.axis is not None:
                move.stalled_at[event.axis] = event.u
                continue
            self._settle(move, event.u, t_event)
            axis = None if event.axis is None else AXIS_NAMES[event.axis]
            if event.switch is not None and event.kind in ("limit", "presence"):
                self._forced.add(event.switch)
            fault = {"stall": Fault.STALL, "limit": Fault.LIMIT, "presence": Fault.PRESENCE}
            self._enter_fault(fault[event.kind], axis, State.FAULT)
            return
        if now >= move.timing.t_end_s:
            self._settle(move, move.timing.u_end, move.timing.t_end_s)
            self._scatter(move)
            if move.end_fault is not Fault.NONE:
                self._enter_fault(move.end_fault, None, State.FAULT)
            else:
                self.state = State.IDLE

    def move_elapsed_s(self) -> float | None:
        """The last move's motion time on the rig's clock, as of the last `advance()`
        (None: no move yet)."""
        if self._move_t0_s is None:
            return None
        end = self._move_end_s if self._move_end_s is not None else self.clock.now_s()
        return end - self._move_t0_s

    def _settle(self, move: _Move, u: float, t_s: float) -> None:
        """Come to rest at progress u of the current move, at rig time t_s."""
        self._move_end_s = t_s
        steps = self._steps_at(move, u)
        nut = self._nut_at(move, u)
        self._carriage_mm = self._carriage_at(move, u)
        self._steps = steps
        self._offset_mm = nut - steps / self.steps_per_mm
        self._move = None

    def _scatter(self, move: _Move) -> None:
        """Where a finished move really leaves each carriage that moved: a few micrometres
        off, as no two approaches end alike (the nut, and so the step count, stays)."""
        sigma = self.params.positioning_scatter_mm
        moved = move.target_steps != move.start_steps
        if sigma > 0 and moved.any():
            self._carriage_mm = self._carriage_mm + np.where(
                moved, self._rng.normal(0.0, sigma, 3), 0.0
            )

    def _enter_fault(self, fault: Fault, axis: str | None, state: State) -> None:
        self.state, self.fault, self.fault_axis = state, fault, axis

    def _finish_reference(self) -> None:
        carriage = self.carriage_mm()
        nut = self._steps / self.steps_per_mm + self._offset_mm
        n = self.params.reference_samples
        for i, (adc, axis) in enumerate(zip(self._adcs, self.rig.axes, strict=True)):
            # The median, not the mean: one noise spike must not shift the reference.
            now = self.clock.now_s()
            counts = float(np.median([adc.sample(carriage[i], now) for _ in range(n)]))
            self._steps[i] = round(axis.pot.counts_to_mm(counts) * self.steps_per_mm[i])
        self._offset_mm = nut - self._steps / self.steps_per_mm
        self._reference_end_s = None
        self.state = State.IDLE

    # --- readings (call advance() first) -------------------------------------------------

    def _u_now(self) -> float:
        assert self._move is not None
        return self._move.timing.u_at(self.clock.now_s())

    def steps(self, u: float | None = None) -> tuple[int, int, int]:
        """The step counts now (at progress `u` of the move, when the caller has it)."""
        move = self._move
        if move is None:
            s = self._steps
        else:
            s = self._steps_at(move, self._u_now() if u is None else u)
        return int(s[0]), int(s[1]), int(s[2])

    def carriage_mm(self, u: float | None = None) -> np.ndarray:
        """Where the carriages are now (at progress `u` of the move, when the caller has it)."""
        move = self._move
        if move is None:
            return self._carriage_mm.copy()
        return self._carriage_at(move, self._u_now() if u is None else u)

    def progress_now(self) -> float | None:
        """The current move's progress now; None when nothing moves."""
        return None if self._move is None else self._u_now()

    def pot_counts(self, carriage_mm: np.ndarray | None = None) -> PotCounts:
        """The three ADC readings now (of `carriage_mm` when the caller has it already)."""
        c = self.carriage_mm() if carriage_mm is None else carriage_mm
        now = self.clock.now_s()
        a, b, d = self._adcs
        return PotCounts(
            a.sample(float(c[0]), now), b.sample(float(c[1]), now), d.sample(float(c[2]), now)
        )

    def switches(self, carriage_mm: np.ndarray | None = None) -> Switches:
        """The switches now (of `carriage_mm` when the caller has it already)."""
        c = self.carriage_mm() if carriage_mm is None else carriage_mm
        tripped = set(self._forced)
        for i, name in enumerate(AXIS_NAMES):
            if c[i] <= self.switch_min_mm[i]:
                tripped.add(f"{name}_min")
            if c[i] >= self.switch_max_mm[i]:
                tripped.add(f"{name}_max")
        if self.presence:
            tripped.add("presence")
        return Switches(**{name: True for name in tripped}) if tripped else _NO_SWITCHES

    @property
    def moving(self) -> bool:
        return self._move is not None

    def nut_offset_mm(self) -> tuple[float, float, float]:
        """Each nut's position minus its step count's (mm): the frame the step counts
        were referenced in, relative to the carriages' own (for tests of the truth)."""
        o = self._offset_mm
        return float(o[0]), float(o[1]), float(o[2])

    def true_pose(self, theta_deg: float) -> tuple[float, float, float]:
        """Where the model really is now (x_mm, y_mm, alpha_deg): the truth's kinematics of
        the carriages, for tests that measure against the truth (the rig file's without one)."""
        truth = self.params.truth or SimTruth()
        pose = truth.pose(self.rig, self.carriage_mm(), theta_deg)
        return float(pose.x_mm), float(pose.y_mm), float(pose.alpha_deg)


def _adc(truth: SimTruth | None, axis: AxisConfig, params: SimParams, i: int) -> Adc:
    """Axis i's ADC: the truth's potentiometer where there is one, else the rig file's
    calibration with the parameters' INL; the drift always."""
    adc = replace(params.adc, drift_counts_per_h=params.pot_drift_counts_per_h)
    stroke = (axis.stroke_mm.min, axis.stroke_mm.max)
    if truth is None:
        if params.pot_inl_fraction == 0:
            return Adc(axis.pot, adc, seed=params.seed + i)
        pot = PotTruth(inl_fraction=params.pot_inl_fraction)
        return Adc(axis.pot, adc, seed=params.seed + i, transfer=PotTransfer(pot, axis.pot, stroke))
    pot = truth.pots[i]
    if pot.noise_counts is not None:
        adc = replace(adc, noise_counts_rms=pot.noise_counts)
    transfer = PotTransfer(pot, axis.pot, stroke)
    return Adc(axis.pot, adc, seed=params.seed + i, transfer=transfer)
