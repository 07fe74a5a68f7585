"""Starting a campaign: inputs, plan, resume, the log's header, then the session.

`run_campaign` is everything `cts run` does once its options are parsed; it
raises campaign.errors failures, which the command line turns into exit codes.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from campaign import __version__, output
from campaign.errors import InvalidInput, RunFailed, SafetyRefusal
from campaign.interrupts import MACHINE, AbortSignal, State
from campaign.log import (
    ALL_CHANNELS,
    CampaignLocked,
    Channel,
    LogFailed,
    LogWriter,
    PartialLogExists,
    Prior,
    ResumeError,
    describe_changes,
    mark_resumed,
    newest_of,
    read_prior,
    resumed_by,
    sha256,
)
from campaign.planning import (
    Approach,
    Inputs,
    Order,
    Plan,
    open_inputs_or_exit,
    plan_or_exit,
    refusal_problems,
)
from campaign.runner.display import ConsoleDisplay
from campaign.runner.ledger import counts_line
from campaign.runner.operator import Operator
from campaign.runner.progress import time_to_go
from campaign.runner.session import Outcome, RunOptions, Session
from campaign.runner.sim_firmware import in_process_can_firmware
from campaign.runner.unattended import refuse_unattended_hardware
from campaign.steps import STEP_KINDS, StepKind, step_channels, step_schemas
from cts_core.gate import MoveGate
from cts_core.rig import Rig
from cts_core.uncertainty import assumed_parts
from drivers.errors import DriverError, InvalidDriverSpec
from drivers.status import TimeBase
from drivers.uri import open_driver
from schemas.expand import PointKey

if TYPE_CHECKING:
    from campaign.log import LiveView

DEMO_MATRIX = Path(__file__).resolve().parent.parent / "demo" / "quick-demo.yaml"
# `cts demo --trajectory`: its DAQ address is the one the demo's own simulated DAQ serves.
TRAJECTORY_DEMO_MATRIX = DEMO_MATRIX.with_name("trajectory-demo.yaml")
TRAJECTORY_DEMO_DAQ = "127.0.0.1:7600"


def default_log_path(campaign: str) -> Path:
    return Path(f"{campaign}-{time.strftime('%Y%m%d-%H%M%S')}.mcap")


def _prior(
    resume: Path | None,
    inputs: Inputs,
    csvs: dict[str, bytes],
    operator: Operator,
    yes: bool,
    locks: ExitStack,
) -> Prior | None:
    """The chain of logs to resume, each locked before it is read (held with `locks`), and
    checked: not resumed already, its inputs unchanged, its decisions readable (the
    operator decides otherwise; --yes refuses)."""
    if resume is None:
        return None
    try:
        prior = read_prior(resume, locks)
        later = resumed_by(resume)
    except ResumeError as exc:
        raise InvalidInput(str(exc)) from None
    except CampaignLocked as exc:
        raise InvalidInput(f"{exc}; nothing moved") from None
    if later:
        raise InvalidInput(
            f"{resume} was resumed already, by {later[-1]}: resuming it again would do the "
            f"points done there again; continue from the campaign's newest log: cts run "
            f"{inputs.matrix.file} --resume {_newest(later[-1])}"
        )
    if prior.campaign != inputs.matrix.campaign:
        raise InvalidInput(
            f"{resume} is a log of campaign '{prior.campaign}', not '{inputs.matrix.campaign}'"
        )
    changes = describe_changes(
        prior,
        inputs.matrix.text,
        inputs.rig_text,
        sha256(inputs.matrix.text.encode()),
        sha256(inputs.rig_text.encode()),
        {name: data.decode("utf-8", errors="replace") for name, data in csvs.items()},
    )
    for note in prior.notes:
        output.message(f"resume: {note}")
    if prior.unproven:
        if yes:
            raise InvalidInput(
                f"{prior.unproven[0]}: the log cannot prove what was decided there; resume "
                "without --yes to decide"
            )
        if not operator.confirm(
            "The log is damaged where decisions may have been: a point decided there is done "
            "again. Resume?"
        ):
            raise InvalidInput("resume declined: the log is damaged")
    if changes:
        for line in changes:
            output.message(f"resume: {line}")
        if yes:
            raise InvalidInput(
                "the inputs changed since the logged session; resume without --yes to decide"
            )
        if not operator.confirm("Resume with the changed inputs?"):
            raise InvalidInput("resume declined: the inputs changed")
    return prior


def _newest(log: Path) -> Path:
    try:
        return newest_of(log)
    except ResumeError:
        return log


def _csv_bytes(inputs: Inputs) -> dict[str, bytes]:
    """Every trajectory CSV the matrix uses, by its path relative to the matrix (as the
    matrix names it, so that the plan can be rebuilt from the log's attachments)."""
    base = inputs.matrix.file.parent.resolve()
    return {
        Path(os.path.relpath(path, base)).as_posix(): path.read_bytes()
        for path in inputs.matrix.csv_files
    }


def _write_header(
    log: LogWriter,
    inputs: Inputs,
    plan: Plan,
    operator: Operator,
    driver_spec: str,
    identity: str,
    prior: Prior | None,
    resume: Path | None,
    log_path: Path,
    time_base: TimeBase,
    approach: Approach,
    csvs: dict[str, bytes],
) -> None:
    matrix_bytes = inputs.matrix.text.encode()
    rig_bytes = inputs.rig_text.encode()
    meta = {
        "software": f"cts {__version__}",
        "campaign": inputs.matrix.campaign,
        "operator": operator.name,
        "operator_mode": "interactive" if operator.interactive else "auto",
        "start_time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "matrix_file": str(inputs.matrix.file),
        "matrix_sha256": sha256(matrix_bytes),
        "rig": inputs.rig.name,
        "rig_file": str(inputs.rig_path),
        "rig_sha256": sha256(rig_bytes),
        "driver": driver_spec,
        "device": identity,
        # Which clock move_s is on, and how fast the rig's runs (inf: a simulator that waits
        # for nothing): the analysis compares planned and moved times on it.
        "clock": time_base.source,
        "rig_per_wall": repr(time_base.rig_per_wall),
        "approach": str(approach.direction),
        "order": plan.order,
        "points": str(len(plan.points)),
        # What the rig file's calibration leaves ASSUMED ("" when all is measured): the
        # measured poses' stated uncertainty leaves it out (cts_core.uncertainty).
        "calibration_assumed": ", ".join(assumed_parts(inputs.rig)),
        "resumes": "",
    }
    if prior is not None and resume is not None:
        meta["resumes"] = _relative(prior.logs[0], log_path.parent)
        meta["resumes_sha256"] = prior.sha256  # of the very bytes read (and locked)
    log.metadata("cts", meta)
    log.attach(f"matrix/{inputs.matrix.file.name}", matrix_bytes)
    log.attach(f"rig/{inputs.rig_path.name}", rig_bytes)
    for name, data in csvs.items():
        log.attach(f"csv/{name}", data, "text/csv")
    log.publish()  # only now does the log exist under its name: with its header


def assumed_note(rig: Rig) -> str:
    """One line when the rig file's calibration is ASSUMED anywhere ('' when all measured)."""
    parts = assumed_parts(rig)
    if not parts:
        return ""
    what = {
        "potentiometers": "the potentiometers",
        "geometry": "the geometry",
        "origin": "the movers' absolute zero (the geometry was fitted in the instrument's frame)",
    }
    named = [what[p] for p in parts]
    listed = named[0] if len(named) == 1 else f"{', '.join(named[:-1])} and {named[-1]}"
    return (
        f"CALIBRATION ASSUMED for {listed} of rig '{rig.name}' "
        "(not measured by cts calibrate): the measured poses and their stated uncertainty "
        "leave that out"
    )


def _relative(path: Path, base: Path) -> str:
    try:
        return str(path.resolve().relative_to(base.resolve()))
    except ValueError:
        return str(path.resolve())


@dataclass(frozen=True, kw_only=True)
class RunRequest:
    """What `cts run` was asked to do (by name only: three of these are safety flags)."""

    matrix: Path
    rig: str | None
    driver: str
    log: Path | None
    operator: Operator
    yes: bool = False
    resume: Path | None = None
    skip_unsafe: bool = False
    order: Order = "as-written"
    options: RunOptions = field(default_factory=RunOptions)
    sim_firmware: bool = False  # start the CAN firmware simulator for can:virtual:CHANNEL
    yes_on_real_hardware: bool = False  # --yes may drive a serial or CAN rig (never resets it)
    sim_truth: Path | None = None  # the simulator's truth (YAML), drivers/sim/truth.py
    live: str | None = None  # [HOST:]PORT: serve the log's channels to Foxglove while it runs
    redo_skipped: bool = False  # with resume: the skipped points are to do again
    steps: Sequence[StepKind] = STEP_KINDS  # the kinds of step a point may run


def run_campaign(request: RunRequest) -> Outcome:
    """Everything `cts run` does, in order; raises CliFailure subclasses for the exit code.

    Ctrl-C and SIGTERM are campaign.interrupts' from here: before the log exists they
    stop at once (exit 1, nothing moved); from then on the session takes them.
    """
    try:
        with MACHINE.installed(State.STARTING):
            return _run_campaign(request)
    except (KeyboardInterrupt, AbortSignal):
        raise RunFailed("interrupted before the session started: nothing moved") from None


def _run_campaign(request: RunRequest) -> Outcome:
    matrix, operator, driver_spec = request.matrix, request.operator, request.driver
    refuse_unattended_hardware(
        driver_spec, request.sim_firmware, request.yes, request.yes_on_real_hardware, operator
    )
    inputs = open_inputs_or_exit(matrix, request.rig, step_schemas(request.steps))
    gate = MoveGate(inputs.rig)  # the plan's and the runner's: one verdict per move
    plan = plan_or_exit(inputs, request.order, request.options.approach, gate)
    if plan.park_problems:
        raise SafetyRefusal(f"{plan.park_problems[0]}; nothing moved")
    if plan.refused and not request.skip_unsafe:
        for problem in refusal_problems(plan, matrix):
            output.message(f"cts: {problem}")
        raise SafetyRefusal(
            f"{plan.refused} of {len(plan.points)} points refused: nothing moved "
            "(fix the matrix, or pass --skip-unsafe to log them as skipped)"
        )
    csvs = _csv_bytes(inputs)  # read once: compared on resume, then attached
    if request.redo_skipped and request.resume is None:
        raise InvalidInput("--redo-skipped continues a campaign: give --resume LOG")
    path = request.log or default_log_path(inputs.matrix.campaign)
    with ExitStack() as stack:
        # Every log of the chain locked before it is read, until the session ends.
        prior = _prior(request.resume, inputs, csvs, operator, request.yes, stack)
        # --redo-skipped: the points skipped before are to do again; only accepted ones are.
        done = (prior.accepted if request.redo_skipped else prior.done) if prior else set()
        if prior is not None:
            _mark_resumed(prior, path)
        if request.sim_firmware:
            stack.enter_context(in_process_can_firmware(driver_spec, inputs.rig))
        live = None if request.live is None else stack.enter_context(_live_view(request.live))
        return _session(request, inputs, plan, prior, done, path, csvs, live, gate)


def _mark_resumed(prior: Prior, path: Path) -> None:
    """Beside the log resumed, that `path` resumes it: before `path` exists, so that no
    later session can resume that log again without knowing (campaign.log.resume)."""
    try:
        mark_resumed(prior.logs[0], path)
    except OSError as exc:
        raise InvalidInput(
            f"cannot record beside {prior.logs[0]} that this session resumes it "
            f"({exc.strerror or exc}): without it a later resume of that log would do this "
            "session's points again; copy the campaign's logs to a folder you can write; "
            "nothing moved"
        ) from None


def _live_view(address: str) -> LiveView:
    """The live view's server, started before anything moves (docs/log-format.md)."""
    from campaign.log import LiveAddressError, LiveView, is_loopback, parse_address

    try:
        host, port = parse_address(address)
        view = LiveView(host, port)
    except LiveAddressError as exc:
        raise InvalidInput(str(exc)) from None
    except Exception as exc:  # the SDK's own error: the port is taken, the host is not ours
        raise InvalidInput(
            f"cannot serve the live view on {address}: {exc}; nothing moved"
        ) from None
    reach = "this computer only" if is_loopback(host) else "THE NETWORK"
    output.message(f"cts: live view (read-only) on {view.url}, open to {reach}")
    return view


def _session(
    request: RunRequest,
    inputs: Inputs,
    plan: Plan,
    prior: Prior | None,
    done: set[PointKey],
    path: Path,
    csvs: dict[str, bytes],
    live: LiveView | None,
    gate: MoveGate,
) -> Outcome:
    matrix, operator, driver_spec = request.matrix, request.operator, request.driver
    try:
        driver = open_driver(driver_spec, inputs.rig, request.sim_truth)
    except InvalidDriverSpec as exc:
        raise InvalidInput(str(exc)) from None
    except DriverError as exc:
        raise RunFailed(f"cannot connect to the CTS ({driver_spec}): {exc}") from None
    display = ConsoleDisplay(
        output.stdout,
        inputs.rig,
        compact=request.yes or not output.stdout.is_terminal,
        time_base=driver.time_base,
    )
    outcome: Outcome | None = None
    try:
        MACHINE.enter(State.RUNNING)  # from the log's first byte, no signal cuts a write
        try:
            # The kinds of step's channels too: the log names every one from its start.
            log = LogWriter(path, extra_channels=_step_channels(request.steps), live=live)
        except PartialLogExists as exc:
            raise InvalidInput(str(exc)) from None
        except FileExistsError:
            raise InvalidInput(
                f"{path} exists: a log is never overwritten; choose another --log"
            ) from None
        except (OSError, LogFailed) as exc:
            raise InvalidInput(f"cannot create log {path}: {exc}") from None
        with log:
            identity = driver.identity
            who = f"{identity.device} {identity.firmware_version}" if identity else "unknown"
            _write_header(
                log,
                inputs,
                plan,
                operator,
                driver_spec,
                who,
                prior,
                request.resume,
                path,
                driver.time_base,
                request.options.approach,
                csvs,
            )
            log.event("started", f"campaign {inputs.matrix.campaign}, operator {operator.name}")
            assumed = assumed_note(inputs.rig)
            if assumed:
                log.event("calibration", assumed, "warning")
            session = Session(
                inputs=inputs,
                plan=plan,
                driver=driver,
                log=log,
                operator=operator,
                display=display,
                options=request.options,
                done=done,
                attempts=prior.attempts if prior else None,
                gate=gate,
                acquired=prior.acquired if prior else None,
                steps=request.steps,
                trajectories=prior.trajectories if prior else None,
            )

            def announce(routed: Session) -> None:
                display.message(
                    f"Campaign '{inputs.matrix.campaign}' on rig '{inputs.rig.name}' via "
                    f"{driver_spec}: {routed.progress.total} of {len(plan.points)} points to "
                    f"do{_done_before(plan, prior, request.redo_skipped)}, about "
                    f"{time_to_go(routed.time_left(), driver.time_base)}; logging to {path}"
                )
                if assumed:
                    display.message(assumed)

            outcome = session.run(announce)
            MACHINE.enter(State.FINISHING)  # the session has ended: nothing interrupts the close
    except LogFailed as exc:  # the header, the first event, or the log's end
        raise RunFailed(_log_failed(exc, matrix, outcome)) from None
    finally:
        display.close()
        driver.close()
    o = outcome
    display.message(f"{counts_line(o)}; log: {path}")
    if o.log_failed is not None:
        raise RunFailed(_log_failed(o.log_failed, matrix, o))
    if o.refused:
        raise SafetyRefusal(o.reason)
    if o.aborted:
        raise RunFailed(f"aborted: {o.reason}; continue with: cts run {matrix} --resume {path}")
    return o


def _done_before(plan: Plan, prior: Prior | None, redo_skipped: bool) -> str:
    """After a resume, what the logs before did: how many accepted, how many skipped, and
    whether the skipped are done again (--redo-skipped) or how to have them done again."""
    if prior is None:
        return ""
    keys = {p.point.key for p in plan.points}
    accepted = len(prior.accepted & keys)
    skipped = len((prior.done - prior.accepted) & keys)
    text = f" ({accepted} accepted before"
    if not skipped:
        return f"{text})"
    if redo_skipped:
        return f"{text}; the {skipped} skipped before are to do again)"
    return f"{text}, {skipped} skipped before and not redone: --redo-skipped runs them again)"


def _step_channels(kinds: Sequence[StepKind]) -> tuple[Channel, ...]:
    """The channels of the kinds of step that the log does not open with already."""
    return tuple(c for c in step_channels(kinds) if c not in ALL_CHANNELS)


def _log_failed(exc: LogFailed, matrix: Path, outcome: Outcome | None) -> str:
    """One line: the disk refused the log; what it keeps, and how to go on on another disk."""
    path, why = exc.path, exc.cause.strerror or str(exc.cause)
    if not exc.published:
        return (
            f"cannot write the log {path} ({why}): nothing moved and nothing was saved; "
            f"run again with --log on another disk"
        )
    if outcome is not None and not outcome.aborted:
        return (
            f"the campaign is done but its log could not be finished ({why}): {path} keeps "
            f"all {outcome.saved} decisions of this session and reads as cut off by a crash"
        )
    if outcome is None or not outcome.saved:
        kept = f"{path} keeps its header and no decision of this session"
    else:
        many = "s" if outcome.saved > 1 else ""
        kept = (
            f"{path} keeps this session's {outcome.saved} decision{many} up to {outcome.last_saved}"
        )
    moved = "the movers are stopped; " if outcome is not None else "nothing moved; "
    return (
        f"the log could not be written ({why}): {moved}{kept}; continue on another disk "
        f"with: cts run {matrix} --resume {path} --log OTHER_DISK/{path.name}"
    )
