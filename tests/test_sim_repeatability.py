"""The simulator's repeatability is real, and `cts analyze` recovers the scatter put in."""

from __future__ import annotations

import json
import math
from statistics import NormalDist

import numpy as np
import pytest
from runner_support import write_matrix

from campaign.cli import main
from campaign.planning.inputs import open_inputs
from campaign.runner import AutoOperator, RunOptions
from campaign.runner import start as cli_run
from cts_core.kinematics import forward, inverse
from drivers.host import HostDriver
from drivers.sim.adc import AdcParams
from drivers.sim.clock import VirtualClock
from drivers.sim.local import sim_link
from drivers.sim.model import RigModel, SimParams

PASSES = 30
SIGMA_MM = 0.02  # injected: large against the potentiometers' resolution (3-6 um a count)
MATRIX = f"""\
campaign: repeatability
runs:
  - id: S
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    settle_s: 0.2
    repeat: {PASSES}
    tolerance: {{position_mm: 0.5, alpha_deg: 0.5}}
    points:
      - {{x_mm: 10, y_mm: -5, alpha_deg: 0.5}}
      - {{x_mm: 12, y_mm: -8, alpha_deg: 0}}
"""


def chi2_quantile(p: float, k: int) -> float:
    """Wilson-Hilferty: the chi-square quantile to well under 1 % at k = 29."""
    z = NormalDist().inv_cdf(p)
    return k * (1 - 2 / (9 * k) + z * math.sqrt(2 / (9 * k))) ** 3


def _expected_std(rig, x: float, y: float, alpha: float, sigma: float) -> tuple[float, float]:
    """The pose's standard deviation when each mover scatters by sigma: the kinematics'
    Jacobian, numerically."""
    m = inverse(x, y, alpha, 0.0, rig.geometry)
    q = np.array([float(m.dx_mm), float(m.dyf_mm), float(m.dym_mm)])
    h = 1e-4
    jac = []
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = h
        hi, lo = forward(*(q + dq), 0.0, rig.geometry), forward(*(q - dq), 0.0, rig.geometry)
        jac.append(
            (
                (float(hi.x_mm) - float(lo.x_mm)) / (2 * h),
                (float(hi.y_mm) - float(lo.y_mm)) / (2 * h),
            )
        )
    jx, jy = np.array(jac).T
    return sigma * float(np.linalg.norm(jx)), sigma * float(np.linalg.norm(jy))


def test_analyze_recovers_the_injected_positioning_scatter(tmp_path, capsys):
    matrix = write_matrix(tmp_path, MATRIX)
    rig = open_inputs(matrix, None).rig
    params = SimParams(
        initial_mm=rig.park_mm,
        seed=11,
        positioning_scatter_mm=SIGMA_MM,
        backlash_variation_mm=0.0,
        pot_drift_counts_per_h=0.0,
        pot_inl_fraction=0.0,
        adc=AdcParams(noise_counts_rms=0.5),
    )
    driver = HostDriver(sim_link(rig, math.inf, params), rig)
    log = tmp_path / "rep.mcap"
    real_open = cli_run.open_driver
    cli_run.open_driver = lambda spec, rig, *_: driver  # the sim with our parameters
    try:
        options = RunOptions(sample_hz=10.0)  # fewer samples: a faster test, same statistics
        cli_run.run_campaign(
            cli_run.RunRequest(
                matrix=matrix,
                rig=None,
                driver="sim:inf",
                log=log,
                operator=AutoOperator(simulator=True),
                yes=True,
                options=options,
            )
        )
    finally:
        cli_run.open_driver = real_open
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        main(["analyze", str(log), "--format", "json"])
    out, err = capsys.readouterr()
    assert (info.value.code or 0) == 0, err
    spreads = [s for s in json.loads(out)["repeatability"] if s["kind"] == "passes"]
    assert [s["n"] for s in spreads] == [PASSES, PASSES]
    k = PASSES - 1
    low, high = chi2_quantile(0.0005, k), chi2_quantile(0.9995, k)  # a 99.9 % interval
    points = [(10, -5, 0.5), (12, -8, 0.0)]
    for spread, (x, y, alpha) in zip(spreads, points, strict=True):
        for estimate, expected in zip(
            (spread["std_x_mm"], spread["std_y_mm"]),
            _expected_std(rig, x, y, alpha, SIGMA_MM),
            strict=True,
        ):
            ratio = k * estimate**2 / expected**2  # chi-square with k degrees of freedom
            assert low < ratio < high, (estimate, expected)
    with capsys.disabled():
        print(
            f"\ninjected sigma {SIGMA_MM} mm per mover; recovered std x, y: "
            + "; ".join(f"{s['std_x_mm']:.4f}, {s['std_y_mm']:.4f} mm" for s in spreads)
            + "; expected: "
            + "; ".join(
                "{:.4f}, {:.4f} mm".format(*_expected_std(rig, *p, SIGMA_MM)) for p in points
            )
        )


def test_default_simulator_repeats_to_a_few_micrometres_not_to_zero():
    """Without any parameter the simulator scatters (docs/drivers.md): repeat readings of a
    point differ, by micrometres."""
    from schemas.rig import load_rig

    rig = load_rig("ttp")
    clock = VirtualClock()
    model = RigModel(rig, clock, SimParams(initial_mm=rig.park_mm))
    model.start_reference()
    clock.sleep(1.0)
    model.advance()
    ends = []
    for k in range(40):
        target = (0, 0, 0) if k % 2 else (400, 400, 400)
        model.start_move(target)
        clock.sleep(60.0)
        model.advance()
        if k % 2:
            ends.append(model.carriage_mm())
    spread = np.std(np.array(ends), axis=0, ddof=1)
    assert np.all((spread > 0.0005) & (spread < 0.006)), spread  # a few micrometres


@pytest.mark.parametrize(
    "name",
    [
        "positioning_scatter_mm",
        "backlash_variation_mm",
        "pot_inl_fraction",
        "pot_drift_counts_per_h",
    ],
)
def test_repeatability_parameters_refuse_negative_values(name):
    with pytest.raises(ValueError, match=name):
        SimParams(**{name: -1.0})
