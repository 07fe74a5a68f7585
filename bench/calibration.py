"""The calibration's targets against the simulator's truth (issue 21), as figures.

    python bench/calibration.py [--seeds N] [--skip-procedure]

1. The INL correction, on a truth with INL alone (a ripple of 5.5 periods, and a bow, of
   0.05 % of the span, 2 counts of noise): the calibrated potentiometer's largest error over
   the swept range, counts (target: within 2).
2. The geometry fit from 40 random poses at 0.02 mm / 0.005 deg of noise, the instrument in
   a tracker's frame (500, -200) mm turned 1.5 deg, and zeroed at rest: the fitted pose
   against the truth over the workspace clear of the envelope, RMS, in the instrument's
   frame (target: 0.01 mm), over N seeds.
3. The procedure of docs/calibration.md through the installed `cts` command only, on the
   page's truth: pots, plan-geometry with the `instrument` step, the poses visited, the
   geometry fit, then a campaign at 0.05 mm: its measured pose against the truth (target:
   0.02 mm RMS, 0.003 deg) and its verdicts against the truth's (target: 95 %, undecided
   counting against).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))  # the random problem the test draws too

from geometry_problem import random_fit, workspace_difference  # noqa: E402

from campaign.calibration import pots as pots_module  # noqa: E402
from campaign.calibration.pots import PotsRequest, calibrate_pots  # noqa: E402
from cts_core.pot import PotCalibration  # noqa: E402
from drivers.sim.truth import PotTransfer, PotTruth, SimTruth  # noqa: E402
from schemas.rig import load_rig  # noqa: E402

RIG = load_rig("ttp")
AXES = ("dx", "dyf", "dym")

TRUTH = """\
rig: ttp
pots:
  all: {gain_error: 0.01, offset_counts: 50, inl_fraction: 0.0005, noise_counts: 2,
        inl_periods: 5.5}
backlash_mm: {dx: 0.03, dyf: 0.025, dym: 0.035}
geometry_error: {support_length_mm: 1.5, sting_sx_mm: 1.1, sting_sy_mm: -1.9,
                 sting_tip_mm: -0.8, theta_offset_deg: 0.2}
zero_offset_mm: {dx: 0.4, dyf: -0.3, dym: 0.2}
"""
CHECK = """\
campaign: check
defaults:
  settle_s: 0.5
  tolerance: {position_mm: 0.05, alpha_deg: 0.01}
runs:
  - id: A
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    points:
      - {x_mm: 230, y_mm: -5, alpha_deg: 0.5}
      - {x_mm: 260, y_mm: -40, alpha_deg: 2}
      - {x_mm: 285, y_mm: 10, alpha_deg: -3}
  - id: B
    mach: 0.9
    pressure_bar: 1.0
    theta_deg: 4
    points:
      - {x_mm: 240, y_mm: -30, alpha_deg: 4}
      - {x_mm: 265, y_mm: -20, alpha_deg: 5}
      - {x_mm: 250, y_mm: -10, alpha_deg: 3}
"""


def inl(periods: float, folder: Path) -> dict[str, float]:
    """Each potentiometer's largest error over its swept range after the correction."""
    pot = PotTruth(inl_fraction=0.0005, inl_periods=periods, noise_counts=2.0)
    truth = SimTruth(pots=(pot, pot, pot))
    offsets: dict[str, tuple[float, float, float]] = {}
    reference = pots_module._reference

    def remember(driver, log):  # type: ignore[no-untyped-def]
        reference(driver, log)
        offsets["nut"] = driver.link.device.model.nut_offset_mm()

    pots_module._reference = remember
    try:
        result = calibrate_pots(
            PotsRequest(
                driver="sim:inf",
                truth=truth,
                settle_s=0.1,
                out=folder / f"inl-{periods}.yaml",
                log=folder / f"inl-{periods}.mcap",
            )
        )
    finally:
        pots_module._reference = reference
    assert result.written is not None
    calibrated = load_rig(str(result.written))
    errors = {}
    for i, sweep in enumerate(result.sweeps):
        config = list(RIG.axes)[i]
        transfer = PotTransfer(pot, config.pot, (config.stroke_mm.min, config.stroke_mm.max))
        cal: PotCalibration = list(calibrated.axes)[i].pot
        x = np.linspace(min(sweep.position_mm), max(sweep.position_mm), 2000)
        e = [(cal.counts_to_mm(transfer(v + offsets["nut"][i])) - v) * cal.counts_per_mm for v in x]
        errors[sweep.axis] = float(np.max(np.abs(e)))
    return errors


def frame_fit(seed: int, rest: bool) -> tuple[float, float, float]:
    """(distance RMS mm, worst coordinate's RMS mm, alpha RMS deg) over the clear workspace."""
    fit, truth, frame = random_fit(seed, zeroed_at_rest=rest)
    d = workspace_difference(fit, truth, frame)
    per = np.sqrt(np.mean(d[:, :2] ** 2, axis=0))
    return float(np.hypot(*per)), float(per.max()), float(np.sqrt(np.mean(d[:, 2] ** 2)))


def cts(folder: Path, *args: str) -> str:
    done = subprocess.run(
        ["cts", *args], cwd=folder, capture_output=True, text=True, check=False, timeout=1800
    )
    if done.returncode != 0:
        raise SystemExit(f"cts {' '.join(args)}: exit {done.returncode}: {done.stderr}")
    return done.stdout


def procedure(folder: Path, instrument: str, frame: str, mark: bool = False) -> dict[str, float]:
    """The procedure; with `mark`, the instrument also reads the model frame's origin (the
    mean of 25 readings) and the fit takes it as --reference."""
    (folder / "truth.yaml").write_text(TRUTH)
    (folder / "check.yaml").write_text(CHECK)
    if not (folder / "rig-pots.yaml").exists():
        cts(
            folder,
            "calibrate",
            "pots",
            "--driver",
            "sim:inf",
            "--sim-truth",
            "truth.yaml",
            "--out",
            "rig-pots.yaml",
            "--log",
            "pots.mcap",
        )
    tag = frame + ("-mark" if mark else "")
    tie: list[str] = []
    if mark:
        reading = cts(folder, *instrument.split()[1:], "--read-reference", "0,0", "--samples", "25")
        tie = ["--reference", f"{reading.strip()}=0,0", "--reference-sigma-mm", "0.004"]
    cts(
        folder,
        "calibrate",
        "plan-geometry",
        "--rig",
        "rig-pots.yaml",
        "--count",
        "30",
        "--out",
        f"poses-{tag}.yaml",
        "--instrument",
        instrument,
    )
    cts(
        folder,
        "run",
        f"poses-{tag}.yaml",
        "--driver",
        "sim:inf",
        "--sim-truth",
        "truth.yaml",
        "--yes",
        "--log",
        f"poses-{tag}.mcap",
    )
    fit = json.loads(
        cts(
            folder,
            "calibrate",
            "geometry",
            f"poses-{tag}.mcap",
            "--rig",
            "rig-pots.yaml",
            "--frame",
            frame,
            "--out",
            f"rig-cal-{tag}.yaml",
            *tie,
            "--json",
        )
    )
    cts(
        folder,
        "run",
        "check.yaml",
        "--rig",
        f"rig-cal-{tag}.yaml",
        "--driver",
        "sim:inf",
        "--sim-truth",
        "truth.yaml",
        "--yes",
        "--log",
        f"check-{tag}.mcap",
    )
    summary = json.loads(cts(folder, "analyze", f"check-{tag}.mcap", "--format", "json"))
    t = summary["truth"]
    return {
        "measured_position_rms_mm": t["measurement_position_rms_mm"],
        "measured_alpha_rms_deg": t["measurement_alpha_rms_deg"],
        "verdicts_agreeing": t["verdicts_agreeing"],
        "verdicts": t["verdicts_compared"],
        "frame_rotation_deg": fit["params"].get("frame_rotation_deg", float("nan")),
        "position_u_mm": summary["uncertainty"]["position_rms_mm"]
        if summary.get("uncertainty")
        else float("nan"),
        "origin_measured": fit["origin_measured"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--skip-procedure", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for periods, name in ((5.5, "ripple of 5.5 periods"), (0.0, "bow")):
            e = inl(periods, folder)
            shown = ", ".join(f"{a} {v:.2f}" for a, v in e.items())
            print(f"INL alone, {name}: corrected within {shown} counts over the swept range")
        for rest in (False, True):
            rows = np.array([frame_fit(seed, rest) for seed in range(args.seeds)])
            what = "zeroed at rest" if rest else "tracker (500, -200) mm, 1.5 deg"
            print(
                f"geometry fit, {what}, {args.seeds} seeds of 40 random poses: RMS over the "
                f"workspace {rows[:, 0].mean():.4f} mm mean, {rows[:, 0].max():.4f} max "
                f"(distance; worst coordinate {rows[:, 1].mean():.4f} mean, "
                f"{rows[:, 1].max():.4f} max; seed 0: {rows[0, 0]:.4f}); within 0.01 mm: "
                f"{(rows[:, 0] <= 0.01).mean():.0%} of seeds (distance), "
                f"{(rows[:, 1] <= 0.01).mean():.0%} (per coordinate); alpha "
                f"{rows[:, 2].mean():.5f} deg mean"
            )
        if args.skip_procedure:
            return
        tracker = "cts instrument-sim --x-mm 500 --y-mm -200 --rotation-deg 1.5"
        for instrument, frame, mark in (
            ("cts instrument-sim", "model", False),
            (tracker, "instrument", True),
            (tracker, "instrument", False),
        ):
            r = procedure(folder, instrument, frame, mark)
            print(
                f"procedure through cts, instrument '{instrument}', --frame {frame}"
                f"{' with the reference mark' if mark else ', no reference'} (origin measured: "
                f"{r['origin_measured']}; stated u {r['position_u_mm']:.4f} mm): the "
                f"campaign's measured pose against the truth {r['measured_position_rms_mm']:.4f}"
                f" mm, {r['measured_alpha_rms_deg']:.5f} deg RMS; verdicts agreeing "
                f"{r['verdicts_agreeing']} of {r['verdicts']}"
            )


if __name__ == "__main__":
    main()
