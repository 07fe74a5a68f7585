"""Reading a run matrix and expanding it into the points the CTS will visit.

Expansion order is the order written: runs in order; a run with lists of Mach
and pressure becomes one run per (mach, pressure) pair, Mach outermost; within
a run, its point items in order, a grid like nested loops (last axis written
fastest), a CSV row by row; then the whole pass again for each `repeat`.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel

from cts_core.limits import Range
from cts_core.rig import Rig, TunnelTimes

from .common import TunnelTimesSpec
from .files import MAX_YAML_BYTES, FileRefused, read_bounded_text
from .matrix import (
    AxisRange,
    CsvPoints,
    GridPoints,
    Overrides,
    PosePoint,
    RunMatrix,
    WaypointItem,
    matrix_model,
)
from .source import Problem, SourceDoc, SourceError, join_path, load_yaml
from .steps import CONDITIONS_TOLERANCE, STEP_SCHEMAS, Step, StepSchema, StepSetting
from .trajectory import TrajectorySpec
from .trajectory_csv import CsvPose, read_trajectory
from .trajectory_setup import PredictionRow, Trajectory, build_trajectory, read_prediction
from .validation import validate_doc

MAX_POINTS = 100_000  # a whole entry is hundreds to a few thousand points
DEFAULT_SETTLE_S = 1.0
DEFAULT_TOLERANCE_POSITION_MM = 0.05
DEFAULT_TOLERANCE_ALPHA_DEG = 0.01

S = TypeVar("S", bound=BaseModel)
# A point of the matrix by name: its run's id and its index in the run (MatrixPoint.key).
PointKey = tuple[str, int]


@dataclass(frozen=True)
class Origin:
    """Where a point was written: FILE:LINE:COLUMN, and which grid value or CSV row."""

    file: str
    line: int
    column: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"

    def problem(self, message: str) -> Problem:
        return Problem(self.file, self.line, self.column, message)


@dataclass(frozen=True)
class StepSpec:
    """One step of a point as the matrix gives it (docs/acquisition.md): its kind (the
    `StepSchema.key`: "acquire", "conditions", ...) and the transport every kind shares."""

    kind: str
    command: tuple[str, ...]  # empty for a TCP step
    tcp: str  # HOST:PORT; empty for a program
    timeout_s: float
    when: str  # "every-attempt" or "accepted-only"
    attach: bool
    folder: Path  # the matrix's folder: the program runs there, relative paths start there
    origin: Origin  # where the step was written
    # The step as validated (its kind's model): the fields a kind adds to the transport's.
    model: Step | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class PointSteps:
    """What a point runs once it is settled: its steps in the order they run (each kind's
    `StepSchema.order`) and the settings they read (merged through the layers)."""

    specs: tuple[StepSpec, ...] = ()
    settings: tuple[tuple[str, BaseModel], ...] = ()  # (StepSetting.key, merged value)

    def get(self, kind: str) -> StepSpec | None:
        """The step of this kind, if the point has one."""
        return next((s for s in self.specs if s.kind == kind), None)

    def setting(self, setting: StepSetting[S]) -> S:
        """A setting's value at this point (its default where no layer sets it)."""
        for key, value in self.settings:
            if key == setting.key and isinstance(value, setting.model):
                return value
        return setting.default

    # The built-in kinds by name, as the tests and docs read them.
    @property
    def acquire(self) -> StepSpec | None:
        return self.get("acquire")

    @property
    def conditions(self) -> StepSpec | None:
        return self.get("conditions")

    @property
    def tolerance_mach(self) -> float:
        return float(self.setting(CONDITIONS_TOLERANCE).mach or 0.0)

    @property
    def tolerance_pressure_bar(self) -> float:
        return float(self.setting(CONDITIONS_TOLERANCE).pressure_bar or 0.0)


NO_STEPS = PointSteps()

# settle_s, tolerance_position_mm, tolerance_alpha_deg, the steps of a point.
Settings = tuple[float, float, float, PointSteps]


@dataclass(frozen=True)
class Waypoint:
    """A pose moved through on the way to the point after it (a `{waypoint: ...}` item),
    never measured or decided: the detour a refusal proposes, taken."""

    x_mm: float
    y_mm: float
    alpha_deg: float
    origin: Origin


# x_mm, y_mm, alpha_deg, settings, origin and the waypoints before it of one pose of a pass.
PassPose = tuple[float, float, float, Settings, Origin, tuple[Waypoint, ...]]


@dataclass(frozen=True)
class MatrixPoint:
    run: str
    index: int  # 1-based within the run, across repeats (with run: the point's PointKey)
    repeat: int  # 1-based pass number
    point: int  # 1-based position within one pass
    mach: float
    pressure_bar: float
    theta_deg: float
    x_mm: float
    y_mm: float
    alpha_deg: float
    settle_s: float
    tolerance_position_mm: float
    tolerance_alpha_deg: float
    origin: Origin
    steps: PointSteps = field(default=NO_STEPS, compare=False)
    # The poses moved through on the way to it, in order (waypoint items before it).
    waypoints: tuple[Waypoint, ...] = field(default=(), compare=False)
    # The captive trajectory flown from this point (its carriage pose), if any.
    trajectory: Trajectory | None = field(default=None, compare=False)

    @property
    def key(self) -> PointKey:
        return (self.run, self.index)


@dataclass(frozen=True)
class MatrixRun:
    id: str
    written_id: str
    mach: float
    pressure_bar: float
    theta_deg: float
    repeat: int
    points: tuple[MatrixPoint, ...]
    origins: dict[str, Origin]  # of the run's id, mach, pressure_bar, theta_deg
    # Point ranges [start, stop) within one pass that stay in the order written (CSV
    # trajectories): `--order shortest` moves each as a whole, never into pieces.
    blocks: tuple[tuple[int, int], ...] = ()
    pinned: bool = False  # `order: as-written`: the run is never reordered
    # A trajectory run: its one point is the carriage pose, from which it is flown.
    trajectory: Trajectory | None = None


@dataclass(frozen=True)
class ExpandedMatrix:
    campaign: str
    rig: str | None  # as written in the file
    file: Path
    text: str  # the exact file, for hashes and log attachments
    runs: tuple[MatrixRun, ...]
    csv_files: tuple[Path, ...]
    tunnel_times: TunnelTimesSpec | None = None  # as written; over the rig file's

    def tunnel_times_on(self, rig: Rig) -> TunnelTimes:
        """The tunnel's times for this entry: the matrix's, else the rig file's."""
        if self.tunnel_times is None:
            return rig.tunnel_times
        return self.tunnel_times.over(rig.tunnel_times)

    @property
    def points(self) -> list[MatrixPoint]:
        return [p for run in self.runs for p in run.points]


def load_matrix(
    path: Path, steps: tuple[StepSchema, ...] = STEP_SCHEMAS, check_programs: bool = True
) -> ExpandedMatrix:
    """Read, validate and expand a matrix file whose points may hold these kinds of step;
    raises SourceError with every problem.

    `check_programs=False` skips checking that the steps' programs exist: a reader of a
    log's attached matrix (the analysis) needs its points, not the tunnel's programs."""
    text, doc = read_matrix_doc(path)
    matrix = validate_doc(matrix_model(steps), doc)
    return expand(matrix, doc, path, text, steps, check_programs)


def read_matrix_doc(path: Path) -> tuple[str, SourceDoc]:
    """A matrix file's exact text and its YAML (not yet validated); raises SourceError."""
    shown = str(path)
    try:
        text = read_bounded_text(path, MAX_YAML_BYTES)
    except FileNotFoundError:
        raise SourceError([Problem(shown, 0, 0, "no such file")]) from None
    except FileRefused as exc:
        raise SourceError([Problem(shown, 0, 0, str(exc))]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SourceError([Problem(shown, 0, 0, f"cannot read: {exc}")]) from None
    return text, load_yaml(text, shown)


def resolve_program(program: str, folder: Path) -> str | None:
    """The program a step runs, as the runner starts it: a path (relative to the matrix's
    folder) when it holds a slash, else looked up on PATH; None when there is no such
    executable file."""
    if "/" in program:
        path = Path(program) if os.path.isabs(program) else folder / program
        ok = path.is_file() and os.access(path, os.X_OK)
        # Absolute: a relative name without its "./" would be looked up on PATH by exec.
        return os.path.abspath(path) if ok else None
    return shutil.which(program)


def _origin(doc: SourceDoc, path: tuple[Any, ...], key: bool = False) -> Origin:
    mark = doc.mark_for(path, key=key)
    return Origin(doc.file, mark.line, mark.column)


def _axis_values(value: Any) -> list[float]:
    if isinstance(value, AxisRange):
        return value.values()
    if isinstance(value, list):
        return [float(v) for v in value]
    return [float(value)]


def _axis_count(value: Any) -> int:
    if isinstance(value, AxisRange):
        return value.count()
    return len(value) if isinstance(value, list) else 1


def _as_list(value: float | list[float]) -> list[float]:
    return [float(v) for v in value] if isinstance(value, list) else [float(value)]


class _Expander:
    def __init__(
        self,
        matrix: RunMatrix,
        doc: SourceDoc,
        file: Path,
        steps: tuple[StepSchema, ...],
        check_programs: bool = True,
    ) -> None:
        self.matrix = matrix
        self.kinds = steps
        self.check_programs = check_programs
        self.doc = doc
        self.base_dir = file.parent
        self.problems: list[Problem] = []
        self.csv_cache: dict[Path, list[CsvPose]] = {}
        self.step_cache: dict[tuple[Any, ...], StepSpec] = {}
        self.predictions: dict[Path, tuple[PredictionRow, ...]] = {}

    def step(self, kind: str, step: Step, path: tuple[Any, ...]) -> StepSpec:
        """One step, made (and its program checked) once where it was written."""
        if path in self.step_cache:
            return self.step_cache[path]
        spec = StepSpec(
            kind=kind,
            command=tuple(step.command or ()),
            tcp=step.tcp or "",
            timeout_s=float(step.timeout_s),
            when=step.when,
            attach=step.attach,
            folder=Path(os.path.abspath(self.base_dir)),
            origin=_origin(self.doc, path),
            model=step,
        )
        checked = self.check_programs and bool(spec.command)
        if checked and resolve_program(spec.command[0], self.base_dir) is None:
            program = spec.command[0]
            where = (
                ""
                if os.path.isabs(program)
                else " in the matrix's folder"
                if "/" in program
                else " on PATH"
            )
            self.problems.append(
                _origin(self.doc, (*path, "command", 0)).problem(
                    f"{join_path(path)}.command: no executable program '{spec.command[0]}'{where}"
                )
            )
        self.step_cache[path] = spec
        return spec

    def steps(self, *layers: tuple[Overrides, tuple[Any, ...]]) -> PointSteps:
        """Every kind's step and settings: the innermost layer setting a step wins (the
        whole step); a setting's fields are merged, the innermost set field winning."""
        specs: dict[str, StepSpec] = {}
        settings: dict[str, BaseModel] = {}
        for layer, path in layers:  # outermost first
            for kind in self.kinds:
                step = getattr(layer, kind.key, None)
                if step is not None:
                    specs[kind.key] = self.step(kind.key, step, (*path, kind.key))
                for setting in kind.settings:
                    value = getattr(layer, setting.key, None)
                    if value is not None:
                        settings[setting.key] = _merged(
                            settings.get(setting.key, setting.default), value
                        )
        if not specs and all(
            settings.get(s.key, s.default) == s.default for k in self.kinds for s in k.settings
        ):
            return NO_STEPS
        order = {kind.key: kind.order for kind in self.kinds}
        return PointSteps(
            tuple(sorted(specs.values(), key=lambda spec: order[spec.kind])),
            tuple(settings.items()),
        )

    def settings(self, *layers: Overrides, steps: PointSteps = NO_STEPS) -> Settings:
        """settle_s and tolerances: the innermost layer that sets a value wins."""
        settle, position, alpha = (
            DEFAULT_SETTLE_S,
            DEFAULT_TOLERANCE_POSITION_MM,
            DEFAULT_TOLERANCE_ALPHA_DEG,
        )
        for layer in layers:  # outermost first
            if layer.settle_s is not None:
                settle = float(layer.settle_s)
            if layer.tolerance is not None:
                if layer.tolerance.position_mm is not None:
                    position = float(layer.tolerance.position_mm)
                if layer.tolerance.alpha_deg is not None:
                    alpha = float(layer.tolerance.alpha_deg)
        return settle, position, alpha, steps

    def csv_poses(self, item: CsvPoints, path: tuple[Any, ...]) -> tuple[Path, list[CsvPose]]:
        try:
            csv_path = (self.base_dir / item.csv).resolve()
        except (RuntimeError, OSError):  # a symbolic-link loop: read_trajectory says so
            csv_path = self.base_dir / item.csv
        if csv_path not in self.csv_cache:
            shown = str(self.base_dir / item.csv)
            poses, problems = read_trajectory(csv_path, shown, MAX_POINTS)
            if problems:
                at = _origin(self.doc, (*path, "csv"))
                for p in problems:
                    where = "" if p.line > 0 else f" (referenced at {at})"
                    self.problems.append(Problem(p.file, p.line, p.column, p.message + where))
            self.csv_cache[csv_path] = poses
        return csv_path, self.csv_cache[csv_path]

    def item_count(self, item: Any, path: tuple[Any, ...]) -> int:
        if isinstance(item, PosePoint):
            return 1
        if isinstance(item, WaypointItem):
            return 0
        if isinstance(item, GridPoints):
            count = 1
            for axis in item.grid.order:
                count *= _axis_count(getattr(item.grid, axis))
            return count
        return len(self.csv_poses(item, path)[1])

    def one_pass(self, run_index: int) -> tuple[list[PassPose], tuple[tuple[int, int], ...]]:
        """The poses of one pass of a run, each with its settings and origin, and the
        point ranges of its CSV trajectories."""
        run = self.matrix.runs[run_index]
        poses: list[PassPose] = []
        blocks: list[tuple[int, int]] = []
        if run.trajectory is not None:
            steps = self.steps((self.matrix.defaults, ("defaults",)), (run, ("runs", run_index)))
            start = run.trajectory.start
            origin = _origin(self.doc, ("runs", run_index, "trajectory", "start"))
            settings = self.settings(self.matrix.defaults, run, steps=steps)
            pose = (float(start.x_mm), float(start.y_mm), float(start.alpha_deg))
            return [(*pose, settings, origin, ())], ()
        ahead: list[Waypoint] = []  # waypoint items waiting for the point they lead to
        for i, item in enumerate(run.points or ()):
            path = ("runs", run_index, "points", i)
            if isinstance(item, WaypointItem):
                w = item.waypoint
                at = _origin(self.doc, (*path, "waypoint"))
                ahead.append(Waypoint(float(w.x_mm), float(w.y_mm), float(w.alpha_deg), at))
                continue
            before, ahead = tuple(ahead), []
            steps = self.steps(
                (self.matrix.defaults, ("defaults",)), (run, ("runs", run_index)), (item, path)
            )
            settings = self.settings(self.matrix.defaults, run, item, steps=steps)
            first = len(poses)
            if isinstance(item, PosePoint):
                origin = _origin(self.doc, path)
                pose = (float(item.x_mm), float(item.y_mm), float(item.alpha_deg))
                poses.append((*pose, settings, origin, ()))
            elif isinstance(item, GridPoints):
                origin = _origin(self.doc, (*path, "grid"))
                for pose in _grid_poses(item):
                    poses.append((*pose, settings, origin, ()))
            else:
                _, rows = self.csv_poses(item, path)
                shown = str(self.base_dir / item.csv)
                blocks.append((len(poses), len(poses) + len(rows)))
                for row in rows:
                    at = Origin(shown, row.line, 1)
                    poses.append((row.x_mm, row.y_mm, row.alpha_deg, settings, at, ()))
            if before and len(poses) > first:  # the waypoints lead to the item's first point
                poses[first] = (*poses[first][:5], before)
        if ahead:
            self.problems.append(
                ahead[-1].origin.problem(
                    f"runs[{run_index}].points: a waypoint leads to the point after it in its "
                    "run: give that point after it"
                )
            )
        return poses, tuple(blocks)

    def trajectory(self, r: int, spec: TrajectorySpec, mach: float) -> Trajectory | None:
        """The run's trajectory at this Mach number (None, with its problems, if invalid)."""
        path = ("runs", r, "trajectory")
        prediction: tuple[Path | None, tuple[PredictionRow, ...]] = (None, ())
        if spec.prediction is not None:
            file = self.base_dir / spec.prediction
            if file not in self.predictions:
                rows, problems = read_prediction(file, str(file))
                at = _origin(self.doc, (*path, "prediction"))
                for p in problems:
                    where = "" if p.line > 0 else f" (referenced at {at})"
                    self.problems.append(Problem(p.file, p.line, p.column, p.message + where))
                self.predictions[file] = rows
            prediction = (file, self.predictions[file])
        trajectory, problems = build_trajectory(spec, mach, self.doc, path, prediction)
        self.problems.extend(p for p in problems if str(p) not in {str(q) for q in self.problems})
        return trajectory

    def trajectory_rules(self, r: int, steps: PointSteps) -> None:
        """What a trajectory run needs beyond its own section: the balance's acquisition at
        every step, steps that run at every step, and one flight (no repeats)."""
        run = self.matrix.runs[r]
        at = _origin(self.doc, ("runs", r, "trajectory"), key=True)
        where = f"runs[{r}].trajectory"
        if steps.acquire is None:
            self.problems.append(
                at.problem(f"{where}: a trajectory needs an acquire step (the balance's loads)")
            )
        for spec in steps.specs:
            if spec.when != "every-attempt":
                self.problems.append(
                    spec.origin.problem(
                        f"{where}: the {spec.kind} step of a trajectory runs at every step: "
                        f"when: {spec.when} cannot be"
                    )
                )
        if run.repeat != 1:
            self.problems.append(
                _origin(self.doc, ("runs", r, "repeat")).problem(
                    f"runs[{r}].repeat: a trajectory is flown once; write another run to fly "
                    "it again"
                )
            )

    def total_count(self) -> int:
        total = 0
        for r, run in enumerate(self.matrix.runs):
            per_pass = sum(
                self.item_count(item, ("runs", r, "points", i))
                for i, item in enumerate(run.points or ())
            ) + (run.trajectory is not None)
            total += (
                per_pass * run.repeat * len(_as_list(run.mach)) * len(_as_list(run.pressure_bar))
            )
        return total

    def run_ids(self) -> None:
        seen: dict[str, Origin] = {}
        for r, run in enumerate(self.matrix.runs):
            origin = _origin(self.doc, ("runs", r, "id"))
            if run.id in seen:
                self.problems.append(
                    origin.problem(
                        f"runs[{r}].id: duplicate run id '{run.id}' "
                        f"(first at line {seen[run.id].line})"
                    )
                )
            else:
                seen[run.id] = origin

    def expand(self) -> list[MatrixRun]:
        self.run_ids()
        total = self.total_count()
        if self.problems:
            return []
        if total > MAX_POINTS:
            self.problems.append(
                _origin(self.doc, ("runs",)).problem(
                    f"runs: the matrix would expand to {_count(total)} points, more than the "
                    f"limit of {MAX_POINTS:,}; check the grid steps and repeats"
                )
            )
            return []
        runs: list[MatrixRun] = []
        seen_ids: dict[str, str] = {}
        for r, run in enumerate(self.matrix.runs):
            poses, blocks = self.one_pass(r)
            if run.trajectory is not None:
                self.trajectory_rules(r, poses[0][3][3])
            machs, pressures = _as_list(run.mach), _as_list(run.pressure_bar)
            origins = {
                key: _origin(self.doc, ("runs", r, key))
                for key in ("id", "mach", "pressure_bar", "theta_deg")
            }
            for mach in machs:
                for pressure in pressures:
                    run_id = (
                        run.id
                        if len(machs) * len(pressures) == 1
                        else f"{run.id}-M{mach:g}-P{pressure:g}"
                    )
                    if run_id in seen_ids:
                        self.problems.append(
                            origins["id"].problem(
                                f"runs[{r}].id: expanded run id '{run_id}' clashes with "
                                f"run '{seen_ids[run_id]}'"
                            )
                        )
                        continue
                    seen_ids[run_id] = run.id
                    trajectory = (
                        None if run.trajectory is None else self.trajectory(r, run.trajectory, mach)
                    )
                    runs.append(
                        _make_run(
                            run_id,
                            run.id,
                            mach,
                            pressure,
                            float(run.theta_deg),
                            run.repeat,
                            poses,
                            origins,
                            blocks,
                            pinned=run.order == "as-written",
                            trajectory=trajectory,
                        )
                    )
        return runs


def _merged(outer: BaseModel, inner: BaseModel) -> BaseModel:
    """`outer` with every field `inner` sets."""
    set_fields = {k: getattr(inner, k) for k in type(inner).model_fields}
    return outer.model_copy(update={k: v for k, v in set_fields.items() if v is not None})


def _grid_poses(item: GridPoints) -> list[tuple[float, float, float]]:
    grid = item.grid
    values = {axis: _axis_values(getattr(grid, axis)) for axis in grid.order}
    combos: list[dict[str, float]] = [{}]
    for axis in grid.order:  # later axes nest inside earlier ones: the last varies fastest
        combos = [{**c, axis: v} for c in combos for v in values[axis]]
    return [(c["x_mm"], c["y_mm"], c["alpha_deg"]) for c in combos]


def _make_run(
    run_id: str,
    written_id: str,
    mach: float,
    pressure: float,
    theta: float,
    repeat: int,
    poses: list[PassPose],
    origins: dict[str, Origin],
    blocks: tuple[tuple[int, int], ...] = (),
    *,
    pinned: bool = False,
    trajectory: Trajectory | None = None,
) -> MatrixRun:
    points = []
    n = len(poses)
    for rep in range(1, repeat + 1):
        for k, (x, y, alpha, (settle, tol_pos, tol_alpha, steps), origin, via) in enumerate(
            poses, start=1
        ):
            points.append(
                MatrixPoint(
                    run=run_id,
                    index=(rep - 1) * n + k,
                    repeat=rep,
                    point=k,
                    mach=mach,
                    pressure_bar=pressure,
                    theta_deg=theta,
                    x_mm=x,
                    y_mm=y,
                    alpha_deg=alpha,
                    settle_s=settle,
                    tolerance_position_mm=tol_pos,
                    tolerance_alpha_deg=tol_alpha,
                    origin=origin,
                    steps=steps,
                    waypoints=via,
                    trajectory=trajectory,
                )
            )
    return MatrixRun(
        id=run_id,
        written_id=written_id,
        mach=mach,
        pressure_bar=pressure,
        theta_deg=theta,
        repeat=repeat,
        points=tuple(points),
        origins=origins,
        blocks=blocks,
        pinned=pinned,
        trajectory=trajectory,
    )


def expand(
    matrix: RunMatrix,
    doc: SourceDoc,
    file: Path,
    text: str,
    steps: tuple[StepSchema, ...] = STEP_SCHEMAS,
    check_programs: bool = True,
) -> ExpandedMatrix:
    """Every point of the matrix, in the order written; raises SourceError with every problem."""
    expander = _Expander(matrix, doc, file, steps, check_programs)
    runs = expander.expand()
    if expander.problems:
        raise SourceError(expander.problems)
    return ExpandedMatrix(
        campaign=matrix.campaign,
        rig=matrix.rig,
        file=file,
        text=text,
        runs=tuple(runs),
        csv_files=(*expander.csv_cache, *expander.predictions),
        tunnel_times=matrix.tunnel_times,
    )


def check_conditions(matrix: ExpandedMatrix, rig: Rig) -> list[Problem]:
    """Mach, pressure and theta of every run against the rig's ranges."""
    problems: list[Problem] = []
    reported: set[tuple[str, str]] = set()
    for run in matrix.runs:
        for key, value, allowed, unit in _ranges(run, rig):
            if allowed.contains(value) or (run.written_id, f"{key}={value}") in reported:
                continue
            reported.add((run.written_id, f"{key}={value}"))
            problems.append(
                run.origins[key].problem(
                    f"run {run.written_id}: {key} {value:g} is outside rig '{rig.name}' range "
                    f"{allowed}{unit}"
                )
            )
    return problems


def run_in_range(run: MatrixRun, rig: Rig) -> bool:
    """Whether a run's Mach, pressure and theta are all within the rig's ranges."""
    return all(allowed.contains(value) for _, value, allowed, _ in _ranges(run, rig))


def _ranges(run: MatrixRun, rig: Rig) -> tuple[tuple[str, float, Range, str], ...]:
    return (
        ("mach", run.mach, rig.mach, ""),
        ("pressure_bar", run.pressure_bar, rig.pressure_bar, " bar"),
        ("theta_deg", run.theta_deg, rig.theta_deg, " deg"),
    )


def _count(n: int) -> str:
    """A count for a person: in full up to a trillion, as a power of ten beyond."""
    return f"{n:,}" if n < 10**12 else f"about 10^{len(str(n)) - 1}"
