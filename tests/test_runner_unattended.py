"""`--yes` on a real rig (issue 17, item 8): refused unless named, and never a reset or homing.

A serial rig here is the firmware simulator on a pseudo-terminal, in this process: to
the host it is a real rig (`serial:/dev/pts/N`), and the test can see the device.
"""

import pytest
from runner_support import QuietDisplay, ScriptedOperator, sim_session, write_matrix

from campaign.cli import main
from campaign.errors import InvalidInput
from campaign.log.reader import read_log
from campaign.runner.operator import AutoOperator
from campaign.runner.start import RunRequest, run_campaign
from campaign.runner.unattended import simulated_driver
from drivers.serial.servers import PtyServer
from drivers.sim.clock import ScaledClock
from drivers.sim.local import sim_device
from drivers.sim.model import SimParams
from drivers.status import State
from drivers.uri import open_driver
from schemas.rig import load_rig

NEAR_PARK = """\
campaign: unattended
runs:
  - id: U
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    settle_s: 0.05
    points:
      - {x_mm: 272, y_mm: -10, alpha_deg: 0}
      - {x_mm: 270, y_mm: -11, alpha_deg: 0.1}
"""


def run_cli(capsys, *args):
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    return info.value.code or 0, out, err


@pytest.fixture
def serial_rig():
    """The firmware simulator behind a pseudo-terminal, powered up at park (unreferenced)."""
    rig = load_rig("ttp")
    device = sim_device(rig, ScaledClock(200.0), SimParams(initial_mm=rig.park_mm))
    with PtyServer(device) as server:
        yield device, f"serial:{server.device_path}"


def events(log):
    return [(e["kind"], e["message"]) for e in read_log(log).decode("/cts/event")]


@pytest.mark.parametrize("driver", ["serial:/nonexistent/tty", "can:socketcan:cts-nowhere"])
def test_yes_is_refused_on_a_serial_or_can_driver(tmp_path, capsys, driver):
    matrix = write_matrix(tmp_path, NEAR_PARK)
    log = tmp_path / "run.mcap"
    code, _, err = run_cli(
        capsys, "run", str(matrix), "--driver", driver, "--yes", "--log", str(log)
    )
    assert code == 2
    assert err == (
        f"cts: --yes refused on a real rig ({driver}): nobody would decide at the terminal; "
        "run without --yes, or add --yes-on-real-hardware (it still never resets a fault or "
        "homes the movers); nothing moved\n"
    )
    assert not log.exists()


def test_the_loud_option_goes_with_yes_only(tmp_path, capsys):
    matrix = write_matrix(tmp_path, NEAR_PARK)
    code, _, err = run_cli(
        capsys,
        "run",
        str(matrix),
        "--driver",
        "serial:/nonexistent/tty",
        "--yes-on-real-hardware",
        "--log",
        str(tmp_path / "x.mcap"),
    )
    assert code == 2 and err == "cts: --yes-on-real-hardware goes with --yes; nothing moved\n"


def test_demo_runs_on_the_simulator_only(tmp_path, capsys):
    code, _, err = run_cli(capsys, "demo", "--driver", "serial:/dev/ttyUSB0")
    assert code == 2 and "cts demo runs on the simulator only" in err and err.count("\n") == 1


def test_which_drivers_the_host_simulates():
    assert simulated_driver("sim") and simulated_driver("sim:inf") and simulated_driver("sim:20")
    assert simulated_driver("can:virtual:x", sim_firmware=True)  # the firmware is in-process
    assert not simulated_driver("can:virtual:x")  # someone else's firmware on that bus
    assert not simulated_driver("can:socketcan:can0", sim_firmware=True)
    assert not simulated_driver("serial:/dev/pts/3")  # even if `cts firmware-sim` answers
    assert not simulated_driver("bogus")


def test_a_real_rig_in_estop_is_not_reset_under_yes(tmp_path, capsys, serial_rig):
    device, driver = serial_rig
    device.estop()  # someone hit the e-stop button
    matrix = write_matrix(tmp_path, NEAR_PARK)
    log = tmp_path / "run.mcap"
    code, _, err = run_cli(
        capsys,
        "run",
        str(matrix),
        "--driver",
        driver,
        "--yes",
        "--yes-on-real-hardware",
        "--log",
        str(log),
    )
    assert code == 1 and err.count("\n") == 1
    assert err.startswith(
        "cts: aborted: the CTS is in ESTOP (ESTOP) and was not reset: --yes never does that "
        "without a person; reset it at the terminal: cts run without --yes, and type 'reset'"
    )
    assert device.model.state is State.ESTOP  # still: nothing reset it
    assert not any(kind in ("reset", "home") for kind, _ in events(log))
    assert read_log(log).decode("/cts/command") == []  # nothing moved
    assert read_log(log).complete


def test_a_real_rig_is_not_homed_under_yes(tmp_path, capsys, serial_rig):
    device, driver = serial_rig
    matrix = write_matrix(tmp_path, NEAR_PARK)
    log = tmp_path / "run.mcap"
    code, _, err = run_cli(
        capsys,
        "run",
        str(matrix),
        "--driver",
        driver,
        "--yes",
        "--yes-on-real-hardware",
        "--log",
        str(log),
    )
    assert code == 1
    assert "the movers are not referenced: --yes never does that without a person; " in err
    assert "home them with cts home" in err
    assert device.model.state is State.UNREFERENCED
    assert not any(kind in ("reset", "home") for kind, _ in events(log))
    assert read_log(log).decode("/cts/command") == []


def test_a_real_rig_homed_by_a_person_runs_under_yes(tmp_path, capsys, serial_rig):
    device, driver = serial_rig
    rig = load_rig("ttp")
    with open_driver(driver, rig) as drv:  # what `cts home` does, a person running it
        drv.home().wait(timeout_s=10)
    matrix = write_matrix(tmp_path, NEAR_PARK)
    log = tmp_path / "run.mcap"
    code, _, err = run_cli(
        capsys,
        "run",
        str(matrix),
        "--driver",
        driver,
        "--yes",
        "--yes-on-real-hardware",
        "--operator",
        "nick",
        "--log",
        str(log),
    )
    assert code == 0, err
    raw = read_log(log)
    assert [p["decision"] for p in raw.decode("/cts/point")] == ["accepted", "accepted"]
    # The operator named is kept under --yes; that the decisions were automatic is its own field.
    assert raw.metadata["cts"]["operator"] == "nick"
    assert raw.metadata["cts"]["operator_mode"] == "auto"
    assert {(p["operator"], p["mode"]) for p in raw.decode("/cts/point")} == {("nick", "auto")}
    assert not any(kind in ("reset", "home") for kind, _ in events(log))
    assert device.model.state is State.IDLE  # parked at the end, as referenced by the person


def test_an_operator_for_a_simulator_cannot_drive_a_real_rig(tmp_path):
    matrix = write_matrix(tmp_path, NEAR_PARK)
    request = RunRequest(
        matrix=matrix,
        rig=None,
        driver="serial:/nonexistent/tty",
        log=tmp_path / "x.mcap",
        operator=AutoOperator(simulator=True),
        yes=True,
        yes_on_real_hardware=True,
    )
    with pytest.raises(InvalidInput, match="an operator for a simulator would reset and home"):
        run_campaign(request)


def test_the_auto_operator_resets_nothing_unless_told_it_is_a_simulator(tmp_path):
    rig = sim_session(tmp_path, text=NEAR_PARK)
    rig.driver.estop()
    outcome = rig.run(AutoOperator())
    assert outcome.aborted and outcome.accepted == 0
    assert "ESTOP (ESTOP) and was not reset: --yes never does that" in outcome.reason
    assert rig.driver.link.device.model.state is State.ESTOP
    assert read_log(rig.log_path).decode("/cts/command") == []


@pytest.mark.parametrize(
    ("operator", "who"),
    [
        (AutoOperator(name="erin", simulator=True), "erin (--yes)"),
        (ScriptedOperator(name="dana"), "dana"),
    ],
)
def test_every_reset_and_homing_is_logged_with_who_decided(tmp_path, operator, who):
    rig = sim_session(tmp_path, text=NEAR_PARK)
    rig.driver.estop()
    outcome = rig.run(operator, QuietDisplay())
    assert not outcome.aborted, outcome.reason
    actions = [(k, m) for k, m in events(rig.log_path) if k in ("reset", "home")]
    assert actions == [
        ("reset", f"resetting the CTS from ESTOP (ESTOP) before the campaign (decided by {who})"),
        (
            "home",
            f"referencing the movers on the potentiometers before the campaign (decided by {who})",
        ),
    ]
