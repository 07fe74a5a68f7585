"""`cts calibrate pots`: the potentiometers and the backlash against the step counts.

With the rig referenced, each axis in turn sweeps N positions over the clear part
of its stroke, first moving positive, then negative, the other axes at park.
Every move is path-checked by the campaign's gate (`cts_core.gate`). At each
position the settled potentiometer is sampled; `cts_core.calibration.fit_pot`
fits the counts against the step counts' millimetres (docs/calibration.md).
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from campaign import output
from campaign.calibration.outputs import RigOutput
from campaign.calibration.rigtext import Change, number, stamp
from campaign.errors import InvalidInput, RunFailed, SafetyRefusal
from campaign.files import check_outputs
from campaign.log import (
    CALIBRATION_CHANNELS,
    CALIBRATION_FIT,
    CALIBRATION_POINT,
    COMMAND,
    SAMPLE,
    LogWriter,
    encode_sample,
    sha256,
)
from cts_core.calibration import PotFit, fit_linearity, fit_pot
from cts_core.gate import check_moves
from cts_core.kinematics import AXIS_NAMES, Movers3
from cts_core.pot import Linearity
from cts_core.rig import AxisConfig, Rig
from cts_core.steps import movers_to_steps
from drivers.status import steps_tuple

if TYPE_CHECKING:
    from drivers.base import Driver
    from drivers.sim.truth import SimTruth
    from schemas.rig_record import CalibrationSpec

RUN = "calibrate-pots"


@dataclass(frozen=True)
class PotsRequest:
    rig: str = "ttp"
    driver: str = "sim"
    axes: tuple[str, ...] = AXIS_NAMES
    points: int = 61  # per direction: the INL table's knots (docs/calibration.md)
    samples: int = 20
    sample_period_s: float = 0.02
    settle_s: float = 0.5
    theta_deg: float = 0.0
    end_margin_mm: float = 5.0  # kept from each stroke end: a pot off by mm must not trip a switch
    max_rms_mm: float = 0.2  # refuse a fit whose residual RMS is above this...
    max_gain_change: float = 0.05  # ...or whose gain is this far off the old one, without force
    force: bool = False
    out: Path | None = None
    plot: Path | None = None
    log: Path | None = None
    truth: SimTruth | None = None  # the simulator's truth (sim drivers only)


@dataclass
class AxisSweep:
    axis: str
    clear_mm: tuple[float, float]
    stroke_mm: tuple[float, float]
    position_mm: list[float] = field(default_factory=list)
    direction: list[int] = field(default_factory=list)
    counts_mean: list[float] = field(default_factory=list)
    counts_std: list[float] = field(default_factory=list)
    fit: PotFit | None = None
    linearity: Linearity | None = None  # the INL table from the sweep
    problems: list[str] = field(default_factory=list)

    @property
    def accepted(self) -> bool:
        return not self.problems


@dataclass
class PotsResult:
    sweeps: list[AxisSweep]
    rig_text: str | None  # the new rig file's text (None: nothing fitted)
    written: Path | None
    plot: Path | None
    log: Path


def follower(axis: int) -> int | None:
    """The mover swept along with `axis`: the other Y mover, by the same displacement, so
    that the support stays at its park angle (a Y mover swept alone tilts the support, and
    the store into the envelope, long before its stroke ends); none for dx."""
    return {1: 2, 2: 1}.get(axis)


def sweep_pose(park: Movers3, axis: int, value: float) -> Movers3:
    """The movers with `axis` at `value`: its follower moved as much, the other at park."""
    q = list(park)
    q[axis] = float(value)
    other = follower(axis)
    if other is not None:
        q[other] = park[other] + float(value) - park[axis]
    return (q[0], q[1], q[2])


def clear_interval(
    rig: Rig, axis: int, park: Movers3, lo: float, hi: float, theta_deg: float, pieces: int = 64
) -> tuple[float, float]:
    """The part of [lo, hi] the axis can sweep from park (its follower with it, the other
    at park), every piece of the way path-checked: from park outwards until the first
    refused piece."""
    start = min(max(park[axis], lo), hi)
    ends = []
    for end in (lo, hi):
        grid = np.linspace(start, end, pieces + 1)
        froms = [park, *(sweep_pose(park, axis, v) for v in grid[:-1])]
        tos = [sweep_pose(park, axis, v) for v in grid]
        checks = check_moves(rig, np.array(froms), np.array(tos), np.full(pieces + 1, theta_deg))
        reached = park[axis] if not checks[0].ok else grid[0]
        for k in range(1, pieces + 1):
            if not checks[k].ok:
                break
            reached = grid[k]
        ends.append(float(reached))
    return ends[0], ends[1]


class _Mover:
    """Moves one target at a time, each path-checked from where the movers are."""

    def __init__(self, driver: Driver, rig: Rig, theta_deg: float, log: LogWriter) -> None:
        self.driver, self.rig, self.theta_deg, self.log = driver, rig, theta_deg, log
        self.seq = 0

    def position_mm(self) -> Movers3:
        return self.driver.status().steps_mm(self.rig)

    def to(self, target_mm: Movers3) -> None:
        from cts_core.motion import move_time_one_s
        from drivers.timeouts import move_timeout_s

        start_mm = self.position_mm()
        check = check_moves(
            self.rig, np.array([start_mm]), np.array([target_mm]), np.array([self.theta_deg])
        )[0]
        if not check.ok:
            raise SafetyRefusal(f"refused, nothing moved: {check.reason}")
        start = movers_to_steps(start_mm, self.rig.steps_per_mm)
        target = movers_to_steps(target_mm, self.rig.steps_per_mm)
        start_steps, target_steps = steps_tuple(start), steps_tuple(target)
        delta = (
            target_mm[0] - start_mm[0],
            target_mm[1] - start_mm[1],
            target_mm[2] - start_mm[2],
        )
        expected = move_time_one_s(delta, self.rig.speed_limits_mm_s, self.rig.accel_limits_mm_s2)
        t0 = self.driver.now_s()
        operation = self.driver.move_to(target)
        self.driver.sleep(expected)  # the move's own time first: no polling all the way
        operation.wait(timeout_s=move_timeout_s(expected))
        self.seq += 1
        self.log.write(
            COMMAND,
            {
                "kind": "move",
                "purpose": "calibration",
                "seq": self.seq,
                "run": RUN,
                **{f"{a}_steps": int(v) for a, v in zip(AXIS_NAMES, target_steps, strict=True)},
                **{f"from_{a}_steps": int(v) for a, v in zip(AXIS_NAMES, start_steps, strict=True)},
                "planned_move_s": expected,
                "move_s": self.driver.now_s() - t0,
                "outcome": "done",
            },
        )


def _sample(mover: _Mover, request: PotsRequest, axis: int, index: int) -> tuple[int, float, float]:
    """Settle, then the axis's step count and its potentiometer's mean and sigma."""
    driver, rig = mover.driver, mover.rig
    driver.sleep(request.settle_s)
    counts: list[int] = []
    status = driver.status()
    for _ in range(request.samples):
        status = driver.status()
        pots = status.pot_counts.as_tuple()
        counts.append(int(pots[axis]))
        mover.log.write(SAMPLE, encode_sample(RUN, index, 0, "settle", pots, status.pot_mm(rig)))
        driver.sleep(request.sample_period_s)
    steps = steps_tuple(status.steps)[axis]
    values = np.array(counts, dtype=np.float64)
    return int(steps), float(values.mean()), float(values.std(ddof=1))


def sweep_axis(mover: _Mover, request: PotsRequest, axis: int) -> AxisSweep:
    rig = mover.rig
    name = AXIS_NAMES[axis]
    config = list(rig.axes)[axis]
    stroke = (config.stroke_mm.min, config.stroke_mm.max)
    lo, hi = stroke[0] + request.end_margin_mm, stroke[1] - request.end_margin_mm
    other = follower(axis)
    if other is not None:  # the follower keeps its margin from its own stroke's ends
        shift = rig.park_mm[axis] - rig.park_mm[other]
        follows = list(rig.axes)[other].stroke_mm
        lo = max(lo, follows.min + request.end_margin_mm + shift)
        hi = min(hi, follows.max - request.end_margin_mm + shift)
    clear = clear_interval(rig, axis, rig.park_mm, lo, hi, request.theta_deg)
    sweep = AxisSweep(name, clear, stroke)
    if (clear[0], clear[1]) != (lo, hi):
        output.message(
            f"cts: {name}: only {clear[0]:.2f}..{clear[1]:.2f} mm of {lo:g}..{hi:g} mm is clear "
            "of the envelope (the other Y mover with it, dx at park); sweeping that part"
        )
        mover.log.event(
            "calibration", f"{name}: sweeping the clear part {clear[0]:.2f}..{clear[1]:.2f} mm"
        )
    # Far enough past the end positions to take up the backlash before the first one.
    approach = max(0.5, 10.0 * config.backlash_mm)
    first, last = clear[0] + approach, clear[1] - approach
    if not last - first > 0 or request.points < 2:
        sweep.problems.append(f"the clear part {clear[0]:.2f}..{clear[1]:.2f} mm is too short")
        return sweep
    positions = np.linspace(first, last, request.points)
    step = 1.0 / config.steps_per_mm
    positions = np.round(positions / step) * step

    def at(value: float) -> Movers3:
        return sweep_pose(rig.park_mm, axis, value)

    index = 0
    for direction, pre, order in ((1, clear[0], positions), (-1, clear[1], positions[::-1])):
        mover.to(at(pre))
        for p in order:
            mover.to(at(p))
            steps, mean, std = _sample(mover, request, axis, index)
            position = steps / config.steps_per_mm
            sweep.position_mm.append(position)
            sweep.direction.append(direction)
            sweep.counts_mean.append(mean)
            sweep.counts_std.append(std)
            mover.log.write(
                CALIBRATION_POINT,
                {
                    "axis": name,
                    "index": index,
                    "direction": direction,
                    "steps": steps,
                    "position_mm": position,
                    "counts_mean": mean,
                    "counts_std": std,
                    "samples": request.samples,
                },
            )
            index += 1
    mover.to(rig.park_mm)
    sweep.fit = fit_pot(
        np.array(sweep.position_mm),
        np.array(sweep.direction, dtype=np.float64),
        np.array(sweep.counts_mean),
        np.array(sweep.counts_std),
        request.samples,
    )
    try:
        sweep.linearity = fit_linearity(
            np.array(sweep.position_mm), np.array(sweep.counts_mean), sweep.fit, request.samples
        )
    except ValueError as exc:
        sweep.problems.append(f"no linearity table: {exc}")
    _judge(sweep, config.pot.counts_per_mm, request)
    return sweep


def _judge(sweep: AxisSweep, old_gain: float, request: PotsRequest) -> None:
    fit = sweep.fit
    assert fit is not None
    change = fit.counts_per_mm / old_gain - 1.0
    if abs(change) > request.max_gain_change:
        sweep.problems.append(
            f"gain {fit.counts_per_mm:.3f} counts/mm is {change:+.1%} off the rig file's "
            f"{old_gain:g} (limit {request.max_gain_change:.0%})"
        )
    if not fit.inl_rms_mm <= request.max_rms_mm:
        sweep.problems.append(
            f"residual RMS {fit.inl_rms_mm:.4f} mm is above the limit {request.max_rms_mm:g} mm"
        )
    if fit.backlash_mm < 0:
        sweep.problems.append(f"negative backlash {fit.backlash_mm:.4f} mm: the sweep is suspect")


def pot_changes(
    axis: str,
    counts_at_zero: float,
    counts_per_mm: float,
    backlash_mm: float,
    linearity: Linearity | None,
    note: str,
) -> list[Change]:
    """The rig file's values for one potentiometer: its line, its backlash, its table."""
    pot = ("axes", axis, "pot")
    changes = [
        Change((*pot, "counts_at_zero"), round(counts_at_zero, 2), note),
        Change((*pot, "counts_per_mm"), round(counts_per_mm, 5), ""),
        Change(
            ("axes", axis, "backlash_mm"),
            round(max(backlash_mm, 0.0), 5),
            "the hysteresis between directions",
        ),
    ]
    if linearity is not None:
        table = {
            "counts": [round(c, 2) for c in linearity.counts],
            "inl_counts": [round(v, 2) for v in linearity.inl_counts],
            "residual_counts": round(linearity.residual_counts, 3),
            "uncorrected_counts": round(linearity.uncorrected_counts, 3),
        }
        knots = f"{len(linearity.counts)} knots, {linearity.residual_counts:.2f} counts left"
        changes.append(Change((*pot, "linearity"), table, knots))
    return changes


def changes_for(sweeps: list[AxisSweep]) -> list[Change]:
    changes = []
    for sweep in sweeps:
        fit = sweep.fit
        if fit is None:
            continue
        note = (
            f"INL RMS {fit.inl_rms_mm:.4f} mm, max {fit.inl_max_mm:.4f} mm, "
            f"noise {fit.noise_counts:.2f} counts"
        )
        changes += pot_changes(
            sweep.axis,
            fit.counts_at_zero,
            fit.counts_per_mm,
            fit.backlash_mm,
            sweep.linearity,
            note,
        )
    return changes


def pots_record(
    sweeps: list[AxisSweep], log: Path, when: str, previous: dict[str, Any] | None
) -> dict[str, Any]:
    """The calibration record's `pots` (docs/rig-file.md): this sweep's axes, and those of
    the previous record that it did not sweep."""
    fitted = {s.axis: s for s in sweeps if s.fit is not None}
    old = previous or {}
    kept = [a for a in AXIS_NAMES if a not in fitted and a in old.get("noise_counts", {})]

    def per_axis(key: str, value: Callable[[AxisSweep], float | None]) -> dict[str, float]:
        values = {a: old[key][a] for a in kept if a in old.get(key, {})}
        for axis, sweep in fitted.items():
            v = value(sweep)
            if v is not None and math.isfinite(v):
                values[axis] = round(v, 3)
        return {a: values[a] for a in AXIS_NAMES if a in values}

    return {
        "when": when,
        "logs": [*(old.get("logs", []) if kept else []), str(log)],
        "noise_counts": per_axis("noise_counts", lambda s: s.fit.noise_counts if s.fit else None),
        "inl_rms_counts": per_axis(
            "inl_rms_counts",
            lambda s: float(np.sqrt(np.mean(s.fit.residual_counts**2))) if s.fit else None,
        ),
        "residual_counts": per_axis(
            "residual_counts", lambda s: s.linearity.residual_counts if s.linearity else None
        ),
    }


def calibrate_pots(request: PotsRequest) -> PotsResult:
    from drivers.errors import DriverError, InvalidDriverSpec
    from drivers.uri import make_driver, parse_driver_spec
    from schemas.rig import load_rig_file
    from schemas.source import SourceError

    for axis in request.axes:
        if axis not in AXIS_NAMES:
            raise InvalidInput(f"--axis {axis}: one of {', '.join(AXIS_NAMES)} or all")
    if request.points < 2 or request.samples < 2:
        raise InvalidInput("--points and --samples must be at least 2")
    try:
        spec, rig_path, text = load_rig_file(request.rig)
    except SourceError as exc:
        raise InvalidInput(str(exc)) from None
    rig = spec.to_rig()
    stamp_now = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    log_path = request.log or Path(f"calibrate-pots-{stamp_now}.mcap")
    plot = request.plot or log_path.with_suffix(".png")
    # Everything that needs nothing measured, before the first motion: the outputs, and
    # whether the rig file takes the values (as they are now, standing in).
    check_outputs([("log", log_path)], force=False)
    rig_output = RigOutput.prepare(
        rig_path,
        text,
        request.out,
        request.force,
        _stand_ins(rig, request.axes, log_path),
        [("plot", plot)],
    )
    try:
        parsed = parse_driver_spec(request.driver)
        driver = make_driver(parsed, rig, sim_truth=request.truth)
    except InvalidDriverSpec as exc:
        raise InvalidInput(str(exc)) from None
    sweeps: list[AxisSweep] = []
    try:
        with LogWriter(log_path, extra_channels=CALIBRATION_CHANNELS) as log:
            log.metadata(
                "cts",
                {
                    "procedure": "calibrate pots",
                    "rig": rig.name,
                    "rig_file": str(rig_path),
                    "rig_sha256": sha256(text.encode()),
                    "driver": request.driver,
                    "points": str(request.points),
                    "samples": str(request.samples),
                    "theta_deg": number(request.theta_deg),
                    "start_time": _dt.datetime.now(_dt.UTC).isoformat(),
                },
            )
            log.attach(f"rig/{rig_path.name}", text.encode())
            driver.connect()
            _reference(driver, log)
            mover = _Mover(driver, rig, request.theta_deg, log)
            mover.to(rig.park_mm)
            for name in request.axes:
                sweep = sweep_axis(mover, request, AXIS_NAMES.index(name))
                sweeps.append(sweep)
                _log_fit(log, sweep, list(rig.axes)[AXIS_NAMES.index(name)])
            log.event("finished", "potentiometer sweep finished")
    except DriverError as exc:
        raise RunFailed(f"{request.driver}: {exc}") from None
    finally:
        driver.close()
    previous = spec.calibration
    return _outputs(request, sweeps, rig_output, log_path, plot, previous)


def _stand_ins(rig: Rig, axes: tuple[str, ...], log: Path) -> list[Change]:
    """The changes a sweep of these axes will make, with the rig file's values standing in
    for the measured ones (`RigOutput.prepare`: the edit is tried before anything moves)."""
    table = Linearity((0.0, 1.0), (0.0, 0.0))
    changes = []
    for name in axes:
        axis = list(rig.axes)[AXIS_NAMES.index(name)]
        pot = axis.pot
        changes += pot_changes(
            name, pot.counts_at_zero, pot.counts_per_mm, axis.backlash_mm, table, ""
        )
    record = pots_record([], log, "now", None)
    return [*changes, Change(("calibration",), {"pots": record}, "")]


def _reference(driver: Driver, log: LogWriter) -> None:
    from drivers.timeouts import HOME_TIMEOUT_S

    if driver.status().state.name == "UNREFERENCED":
        driver.home().wait(HOME_TIMEOUT_S)
        log.event("home", "referenced on the potentiometers")


def _log_fit(log: LogWriter, sweep: AxisSweep, config: AxisConfig) -> None:
    fit = sweep.fit
    if fit is None:
        return
    pot = config.pot
    log.write_durable(
        CALIBRATION_FIT,
        {
            "axis": sweep.axis,
            "counts_at_zero": fit.counts_at_zero,
            "counts_per_mm": fit.counts_per_mm,
            "backlash_mm": fit.backlash_mm,
            "inl_max_mm": fit.inl_max_mm,
            "inl_rms_mm": fit.inl_rms_mm,
            "noise_counts": fit.noise_counts,
            "previous_counts_at_zero": pot.counts_at_zero,
            "previous_counts_per_mm": pot.counts_per_mm,
            "previous_backlash_mm": config.backlash_mm,
            "clear_min_mm": sweep.clear_mm[0],
            "clear_max_mm": sweep.clear_mm[1],
            "accepted": sweep.accepted,
            "reason": "; ".join(sweep.problems),
        },
    )


def _outputs(
    request: PotsRequest,
    sweeps: list[AxisSweep],
    rig_output: RigOutput,
    log: Path,
    plot: Path,
    previous: CalibrationSpec | None,
) -> PotsResult:
    from campaign.calibration.plot import draw_pot_residuals

    fitted = [s for s in sweeps if s.fit is not None]
    new_text = None
    if fitted:
        old = None if previous is None or previous.pots is None else previous.pots.model_dump()
        when = _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()
        record = {"pots": pots_record(fitted, log, when, old)}
        changes = [*changes_for(fitted), Change(("calibration",), record, f"log {log}")]
        new_text = rig_output.render(changes, stamp("pots"))
    result = PotsResult(sweeps, new_text, None, None, log)
    refused = [f"{s.axis}: {p}" for s in sweeps for p in s.problems]
    if request.out is not None and new_text is not None:
        if refused and not request.force:
            draw_pot_residuals(fitted, plot, replace=request.force)  # to see why
            raise SafetyRefusal(
                f"refused to write {request.out}: {'; '.join(refused)} (--force writes it anyway)"
            )
        result.written = rig_output.write(new_text)  # the rig file first: what it is for
    if fitted:
        draw_pot_residuals(fitted, plot, replace=request.force)
        result.plot = plot
    if result.written is None:
        return result
    if previous is not None and previous.geometry is not None:
        output.message(
            f"cts: the geometry calibration of {rig_output.rig_path} no longer holds in "
            f"{result.written} (the movers' zeros are the potentiometers' again): fit the "
            "geometry again (cts calibrate geometry)"
        )
    return result


def _linearity_rows(sweep: AxisSweep, gain: float) -> list[tuple[str, str, str]]:
    table = sweep.linearity
    if table is None:
        return [("linearity table", "none", "")]
    lo, hi = table.range_counts
    return [
        ("linearity table", f"{len(table.counts)} knots", f"counts {lo:.0f} .. {hi:.0f}"),
        (
            "INL left after it",
            f"{table.residual_counts:.2f}",
            f"counts ({table.residual_counts / abs(gain):.4f} mm, sigma)",
        ),
    ]


def report_rows(sweep: AxisSweep, rig: Rig) -> list[tuple[str, str, str]]:
    config = list(rig.axes)[AXIS_NAMES.index(sweep.axis)]
    fit = sweep.fit
    rows = [("clear part swept", f"{sweep.clear_mm[0]:.2f} .. {sweep.clear_mm[1]:.2f}", "mm")]
    if fit is None:
        return [*rows, ("fit", "none", "; ".join(sweep.problems))]
    old = config.pot
    gain_change = fit.counts_per_mm / old.counts_per_mm - 1.0
    rows += [
        ("counts at zero", f"{fit.counts_at_zero:.2f}", f"was {number(old.counts_at_zero)}"),
        (
            "counts per mm",
            f"{fit.counts_per_mm:.4f}",
            f"was {number(old.counts_per_mm)} ({gain_change:+.3%})",
        ),
        ("backlash (hysteresis)", f"{fit.backlash_mm:.4f}", f"mm, was {config.backlash_mm:g}"),
        ("INL max", f"{fit.inl_max_mm:.4f}", "mm"),
        ("INL RMS", f"{fit.inl_rms_mm:.4f}", "mm"),
        ("noise at rest", f"{fit.noise_counts:.2f}", "counts (sigma)"),
        *_linearity_rows(sweep, fit.counts_per_mm),
        ("verdict", "accepted" if sweep.accepted else "REFUSED", "; ".join(sweep.problems)),
    ]
    return rows
