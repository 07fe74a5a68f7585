"""Logs with known errors for the analysis tests: the simulator with an ADC gain error, and
synthetic logs written message by message with exactly chosen errors."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from runner_support import ScriptedOperator, write_matrix

from campaign.errors import RunFailed
from campaign.log.channels import POINT, SAMPLE
from campaign.log.writer import LogWriter
from campaign.planning.inputs import open_inputs
from campaign.runner import start as cli_run
from drivers.host import HostDriver
from drivers.sim.adc import AdcParams
from drivers.sim.local import sim_link
from drivers.sim.model import SimParams

# Two runs at different theta, one with three repeat passes; tolerances differ per run.
MATRIX = """\
campaign: analysis-test
runs:
  - id: A
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    settle_s: 0.2
    tolerance: {position_mm: 0.08, alpha_deg: 0.05}
    points:
      - {x_mm: 10, y_mm: -5, alpha_deg: 0.5}
      - {x_mm: 30, y_mm: -20, alpha_deg: 1}
      - {x_mm: 60, y_mm: -40, alpha_deg: 0}
  - id: B
    mach: 0.9
    pressure_bar: 1.0
    theta_deg: 4
    settle_s: 0.3
    repeat: 3
    tolerance: {position_mm: 0.2, alpha_deg: 0.1}
    points:
      - {x_mm: 30, y_mm: -30, alpha_deg: 4}
      - {x_mm: 50, y_mm: -40, alpha_deg: 2}
"""
GAIN = 1.0003  # every potentiometer reads 0.03 % long: error = (GAIN - 1) * travel from park
NOISE_COUNTS_RMS = 2.0


def gain_log(
    folder: Path,
    reviews: list[str] | None = None,
    name: str = "log.mcap",
    resume: Path | None = None,
    seed: int = 7,
) -> Path:
    """A whole campaign through `cts run`'s own code (header, attachments), on the simulator
    (sim:inf) whose ADCs have a known gain error."""
    matrix = write_matrix(folder, MATRIX)
    rig = open_inputs(matrix, None).rig
    params = SimParams(
        initial_mm=rig.park_mm,
        seed=seed,
        adc=AdcParams(gain=GAIN, noise_counts_rms=NOISE_COUNTS_RMS),
    )
    driver = HostDriver(sim_link(rig, math.inf, params), rig)
    log = folder / name
    real_open = cli_run.open_driver
    cli_run.open_driver = lambda spec, rig, sim_truth=None: driver  # the sim with our parameters
    try:
        cli_run.run_campaign(
            cli_run.RunRequest(
                matrix=matrix,
                rig=None,
                driver="sim:inf",
                log=log,
                operator=ScriptedOperator(reviews=list(reviews or [])),
                yes=True,
                resume=resume,
            )
        )
    except RunFailed:
        pass  # an aborted session still leaves its log
    finally:
        cli_run.open_driver = real_open
    return log


@dataclass(frozen=True)
class Decision:
    """One synthetic /cts/point decision with a chosen error (mm, deg)."""

    run: str
    index: int
    decision: str = "accepted"
    attempt: int = 1
    repeat: int = 1
    point: int = 0  # 0: the index
    error: tuple[float, float, float, float, float, float] | None = (0, 0, 0, 0, 0, 0)
    move_s: float = 2.0
    settle_s: float = 1.0


FIELDS = ("x_mm", "y_mm", "alpha_deg", "dx_mm", "dyf_mm", "dym_mm")


def write_synthetic(
    path: Path,
    decisions: list[Decision],
    campaign: str = "synthetic",
    resumes: str = "",
    samples_per_point: int = 0,
    t0_ns: int = 1_000_000_000_000,
    finish: bool = True,
) -> Path:
    """A log with exactly these decisions (commanded pose from run/index, measured = commanded
    + error); without finish, the file is left as a crash leaves it (no summary, no footer)."""
    log = LogWriter(path)
    log.metadata(
        "cts",
        {
            "campaign": campaign,
            "resumes": resumes,
            "points": str(len(decisions)),
            "order": "as-written",
        },
    )
    log.publish()  # the header durable, then the log under its name (as the runner does)
    t = t0_ns
    for d in decisions:
        commanded = {k: float(d.index * (j + 1)) for j, k in enumerate(FIELDS)}
        measured = None
        if d.error is not None:
            measured = {k: commanded[k] + e for k, e in zip(FIELDS, d.error, strict=True)}
        for s in range(samples_per_point):
            t += 20_000_000
            log.write(
                SAMPLE,
                {
                    "run": d.run,
                    "index": d.index,
                    "attempt": d.attempt,
                    "phase": "settle",
                    "dx_counts": s,
                    "dyf_counts": s,
                    "dym_counts": s,
                    "dx_mm": 0.1 * s,
                    "dyf_mm": 0.2 * s,
                    "dym_mm": 0.3 * s,
                },
                t,
            )
        t += 1_000_000
        error = None if measured is None else {k: measured[k] - commanded[k] for k in FIELDS}
        log.write(
            POINT,
            {
                "run": d.run,
                "index": d.index,
                "repeat": d.repeat,
                "point": d.point or d.index,
                "attempt": d.attempt,
                "decision": d.decision,
                "mach": 0.8,
                "pressure_bar": 1.0,
                "theta_deg": 0.0,
                "commanded": commanded,
                "measured": measured,
                "error": error,
                "in_tolerance": None if measured is None else math.hypot(*d.error[:2]) <= 0.05,
                "note": "",
                "operator": "test",
                "reason": "",
                "move_s": d.move_s,
                "settle_s": d.settle_s,
            },
            t,
        )
        log.flush(durable=True)
    if finish:
        log.close()
    else:
        log._file.close()  # as if killed: no summary, no footer
    return path
