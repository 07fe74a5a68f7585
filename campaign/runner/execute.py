"""Executing the route's legs one at a time: move, sample the potentiometers, settle.

Samples are taken on the driver's clock at `sample_hz` while the movers run and
while they settle, logged to /cts/samples (raw counts and mm) and /cts/pose, and
shown live. Each leg's target is the commanded frame (/cts/pose/commanded), and
the scene (/cts/scene: walls, parent, store and sting) is written with the first
pose, whenever theta changes (the sting's shape in the store's frame depends on
it) and every SCENE_PERIOD_S, so that a viewer that seeks or joins late has it.

A mover whose potentiometer stops following its step count by more than
`stall_threshold_mm` for three samples in a row is a stall: the movers are
e-stopped at once.

Every leg is timed on two clocks: `move_s`, the rig's motion time as the device
reports it (`Status.move_s`, the in-process simulator) or else as the host times
it on the driver's clock (`Driver.time_base`), and `wall_s` on the host's
monotonic clock. Each leg is
one /cts/command message, written when the leg ends however it ends, with what
it really moved.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from campaign.interrupts import checkpoint
from campaign.log import (
    COMMAND,
    COMMANDED_FRAME,
    FRAME,
    POSE_COMMANDED,
    POSE_TRANSFORM,
    SAMPLE,
    SCENE,
    SIM_TRUE_POSE,
    LogWriter,
    encode_pose,
    encode_pose_frame,
    encode_sample,
    scene_update,
    upright_frame,
)
from campaign.planning import Leg
from campaign.runner.measurement import measured_of
from campaign.runner.progress import Motion
from cts_core.gate import Steps3
from cts_core.kinematics import Movers3
from cts_core.rig import AXIS_NAMES, Rig
from cts_core.scene import scene_for
from cts_core.steps import StepTargets, achieved_movers
from drivers.base import Driver
from drivers.errors import DriverTimeout, Stall
from drivers.sim.probe import true_pose_probe
from drivers.status import Status, steps_tuple
from drivers.timeouts import move_timeout_s

_CLOCK_EPS_S = 1e-6
STALL_SAMPLES = 3
# The pose for Foxglove's 3D panel is derived from the samples: 10 Hz is plenty.
POSE_PERIOD_S = 0.1  # consecutive samples off by more than the threshold make a stall
SCENE_PERIOD_S = 30.0  # host seconds between two /cts/scene messages at one theta
# Called with every sample: the motion under way, the potentiometers (mm), and the
# rig-clock seconds since it began (the operator's live line, campaign.runner.progress).
SampleHook = Callable[[Motion, Movers3, float], None]


@dataclass
class Tally:
    """Motion time of one attempt so far, on both clocks (interrupted legs included)."""

    move_s: float = 0.0
    wall_s: float = 0.0


@dataclass(frozen=True)
class Attempt:
    """Which point and attempt the samples belong to."""

    run: str
    index: int
    attempt: int
    theta_deg: float
    target_mm: Movers3 | None = None  # the point's own targets (None: a park leg)

    @property
    def toward(self) -> str:
        """The point the motion serves, for the operator ('' for park legs)."""
        return "" if self.target_mm is None else f"{self.run} point {self.index}"


class Executor:
    def __init__(
        self,
        driver: Driver,
        rig: Rig,
        log: LogWriter,
        sample_hz: float = 50.0,
        stall_threshold_mm: float = 1.0,
        on_sample: SampleHook | None = None,
    ) -> None:
        self.driver = driver
        self.rig = rig
        self.log = log
        self.period_s = 1.0 / sample_hz
        self.stall_threshold_mm = stall_threshold_mm
        self.on_sample = on_sample
        self._last_pose_s = -math.inf
        self._last_phase = ""
        self._scene = scene_for(rig) if rig.collision is not None else None
        self._scene_theta: float | None = None
        self._scene_at = -math.inf
        self._off_count = [0, 0, 0]
        # The step counts of the last status read with the movers still: nothing moves
        # them until the next command, so the next leg's start is known without asking.
        self._still_steps: Steps3 | None = None
        self._motion: Motion | None = None
        self._motion_start_s = 0.0
        # Under --sim-truth only: where the model really is, logged beside what the pots say.
        self._truth = true_pose_probe(driver)

    def position_steps(self) -> Steps3:
        """Where the movers are by their step counts (what the next leg starts from)."""
        if self._still_steps is None:
            status = self.driver.status()
            steps = steps_tuple(status.steps)
            self._still_steps = None if status.moving else steps
            return steps
        return self._still_steps

    @property
    def motion(self) -> Motion | None:
        """The motion under way, or the last one (None before the first)."""
        return self._motion

    def forget_position(self) -> None:
        """After a stop, an e-stop, a reset or homing: ask the device where the movers are."""
        self._still_steps = None

    def sample(self, phase: str, at: Attempt) -> tuple[Status, Movers3]:
        status = self.driver.status()
        self._still_steps = None if status.moving else steps_tuple(status.steps)
        pot = status.pot_mm(self.rig)
        counts = status.pot_counts.as_tuple()
        self.log.write(SAMPLE, encode_sample(at.run, at.index, at.attempt, phase, counts, pot))
        now_s = self.driver.now_s()
        if now_s - self._last_pose_s >= POSE_PERIOD_S or phase != self._last_phase:
            self._log_pose(pot, at)
            self._last_pose_s, self._last_phase = now_s, phase
        if self.on_sample is not None and self._motion is not None:
            self.on_sample(self._motion, pot, now_s - self._motion_start_s)
        return status, pot

    def _begin(self, motion: Motion) -> None:
        self._motion, self._motion_start_s = motion, self.driver.now_s()

    def _log_pose(self, pot: Movers3, at: Attempt) -> None:
        self.log_true_pose("sample", at)
        pose = measured_of(self.rig, pot, at.theta_deg)
        if pose is None:
            return
        t = time.time_ns()
        self._log_scene(at.theta_deg, t)
        self.log.write(POSE_TRANSFORM, encode_pose(t, pose.x_mm, pose.y_mm, pose.alpha_deg), t)

    def log_true_pose(self, kind: str, at: Attempt) -> tuple[float, float, float] | None:
        """SIMULATION ONLY: /sim/true_pose, where the simulated model really is (a `sample`
        at the pose's rate, or at a measured `point`); None, and nothing, on a real rig."""
        if self._truth is None:
            return None
        x, y, alpha = self._truth(at.theta_deg)
        payload = {"kind": kind, "run": at.run, "index": at.index, "attempt": at.attempt}
        payload |= {"theta_deg": at.theta_deg, "x_mm": x, "y_mm": y, "alpha_deg": alpha}
        self.log.write(SIM_TRUE_POSE, payload)
        return x, y, alpha

    def _log_scene(self, theta_deg: float, t: int) -> None:
        if self._scene is None:
            return
        now = time.monotonic()
        if theta_deg == self._scene_theta and now - self._scene_at < SCENE_PERIOD_S:
            return
        self._scene_theta, self._scene_at = theta_deg, now
        self.log.write(FRAME, upright_frame(t), t)
        self.log.write(SCENE, scene_update(self._scene, theta_deg, t), t)

    def _log_commanded(self, movers: Movers3, at: Attempt) -> None:
        pose = measured_of(self.rig, movers, at.theta_deg)
        if pose is None:
            return
        t = time.time_ns()
        self._log_scene(at.theta_deg, t)
        frame = encode_pose_frame(t, COMMANDED_FRAME, pose.x_mm, pose.y_mm, pose.alpha_deg)
        self.log.write(POSE_COMMANDED, frame, t)

    def _check_following(self, status: Status, pot: Movers3) -> None:
        """A stall is a potentiometer off its motor's position for STALL_SAMPLES samples
        in a row: one noise spike on an ADC must not e-stop the rig."""
        steps = status.steps_mm(self.rig)
        for k, (name, s, p) in enumerate(zip(AXIS_NAMES, steps, pot, strict=True)):
            if abs(s - p) <= self.stall_threshold_mm:
                self._off_count[k] = 0
                continue
            self._off_count[k] += 1
            if self._off_count[k] >= STALL_SAMPLES:
                self.driver.estop()
                raise Stall(
                    f"{name} potentiometer at {p:.3f} mm is not following its motor "
                    f"({s:.3f} mm): e-stopped",
                    axis=name,
                )

    def move(self, leg: Leg, at: Attempt, tally: Tally) -> None:
        """Run one leg of the route, sampling; its time goes into `tally` however it ends.

        Raises the driver's typed error if anything stops it; a leg that takes
        far longer than planned is stopped and raises DriverTimeout.
        """
        target = StepTargets(*leg.end_steps)
        dx, dyf, dym = (float(v) for v in achieved_movers(target, self.rig.steps_per_mm))
        goal = (dx, dyf, dym)
        self._begin(Motion(leg.purpose, goal, at.theta_deg, leg.move_s, at.toward, at.target_mm))
        checkpoint()  # a Ctrl-C that came since the last move: before this one is sent
        limit_s = move_timeout_s(leg.move_s)
        self._off_count = [0, 0, 0]
        start_s, start_wall = self.driver.now_s(), time.monotonic()
        outcome = "interrupted"
        status: Status | None = None
        self._still_steps = None
        self._log_commanded(goal, at)
        try:
            operation = self.driver.move_to(target)
            while True:
                # A sample period first: at the start the movers are where the last
                # settle measured them, so a sample there would tell nothing new.
                self.driver.sleep(self.period_s)
                status, pot = self.sample("move", at)
                checkpoint()  # Ctrl-C is taken here: the session stops the movers
                self._check_following(status, pot)
                if operation.observe(status):  # ended: its final status is this sample
                    break
                if self.driver.now_s() - start_s > limit_s:
                    self.driver.stop()
                    raise DriverTimeout(
                        f"move took over {limit_s:.1f} s (planned {leg.move_s:.1f} s)"
                    )
            outcome = "done"
        except BaseException:
            self._still_steps = None  # stopped somewhere: the device says where
            raise
        finally:
            wall_s = time.monotonic() - start_wall
            # The device's own motion time where it reports one; else the host's timing
            # of the move, on the driver's clock (late by up to one sample period).
            reported = None if status is None else status.move_s
            move_s = reported if reported is not None else self.driver.now_s() - start_s
            tally.move_s += move_s
            tally.wall_s += wall_s
            self._log_command(leg, at, move_s, wall_s, outcome)

    def _log_command(
        self, leg: Leg, at: Attempt, move_s: float, wall_s: float, outcome: str
    ) -> None:
        s, e = leg.start_steps, leg.end_steps
        self.log.write(
            COMMAND,
            {
                "kind": "move",
                "purpose": leg.purpose,
                "seq": leg.seq,
                "run": at.run,
                "index": at.index,
                "attempt": at.attempt,
                **{f"{a}_steps": e[k] for k, a in enumerate(AXIS_NAMES)},
                **{f"from_{a}_steps": s[k] for k, a in enumerate(AXIS_NAMES)},
                "planned_move_s": leg.move_s,
                "move_s": move_s,
                "wall_s": wall_s,
                "outcome": outcome,
            },
        )

    def settle(self, settle_s: float, at: Attempt) -> list[Movers3]:
        """Wait `settle_s`, sampling; at least one sample even for no settle time."""
        samples: list[Movers3] = []
        self._begin(Motion("settle", None, at.theta_deg, settle_s, at.toward))
        end = self.driver.now_s() + settle_s
        while True:
            status, pot = self.sample("settle", at)
            checkpoint()
            self.driver.raise_for_fault(status)
            samples.append(pot)
            left_s = end - self.driver.now_s()
            if left_s <= _CLOCK_EPS_S:  # a clock that advances in float steps may fall short
                self.log_true_pose("point", at)  # where the point is measured (simulation)
                return samples
            self.driver.sleep(min(self.period_s, left_s))
