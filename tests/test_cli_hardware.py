"""`cts status`, `home`, `jog`, `park` and `firmware-sim` as a user runs them: output, exit
codes."""

import json
import subprocess
import sys

import pytest

from campaign.cli import main
from cts_core.kinematics import forward
from schemas.rig import load_rig


def run(capsys, *args):
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    return info.value.code, out, err


def test_status_json_on_the_default_sim(capsys):
    code, out, err = run(capsys, "status", "--json")
    assert code in (0, None)
    # Said plainly: not a running campaign's simulator (issue 23 #18), one line.
    assert err.count("\n") == 1 and "fresh simulator" in err and "not a running campaign" in err
    data = json.loads(out)
    # The simulated rig powers up at the rig's park position, dx 275 mm.
    assert data["state"] == "UNREFERENCED" and data["dx_pot_counts"] == 10000 + 275 * 180
    # The model pose from the potentiometers, at theta 0 and saying it was assumed.
    pose = forward(275, -10, -10, 0, load_rig("ttp").geometry)
    assert data["x_mm"] == pytest.approx(float(pose.x_mm), abs=1e-9)
    assert data["y_mm"] == pytest.approx(float(pose.y_mm), abs=1e-9)
    assert (data["theta_deg"], data["theta_assumed"]) == (0.0, True)


def test_status_gives_the_pose_at_the_theta_given(capsys):
    code, out, _ = run(capsys, "status", "--theta", "4", "--json")
    data = json.loads(out)
    pose = forward(275, -10, -10, 4, load_rig("ttp").geometry)
    assert code in (0, None) and (data["theta_deg"], data["theta_assumed"]) == (4.0, False)
    assert data["alpha_deg"] == pytest.approx(float(pose.alpha_deg), abs=1e-9)


def test_jog_never_assumes_a_theta(capsys):
    code, out, err = run(capsys, "jog", "--driver", "sim:inf", "--home", "--dx", "1")
    assert code == 2 and out == "" and "--theta" in err


def test_park_goes_to_park_along_a_path_checked_at_every_theta(capsys):
    code, out, err = run(
        capsys, "jog", "--theta", "0", "--driver", "sim:inf", "--home", "--dx", "-5", "--json"
    )
    assert code in (0, None)
    # Each command is a new simulator at park: park from there is no move, but checked.
    code, out, err = run(capsys, "park", "--driver", "sim:inf", "--home", "--json")
    assert code in (0, None), err
    assert "proven clear at every theta from -15 to 15 deg" in err
    data = json.loads(out)
    assert (data["dx_mm"], data["dyf_mm"], data["dym_mm"]) == (275.0, -10.0, -10.0)


def test_jog_beyond_the_stroke_is_a_safety_refusal_with_no_motion(capsys):
    code, out, err = run(
        capsys, "jog", "--theta", "0", "--driver", "sim:inf", "--home", "--dx", "30"
    )
    assert code == 3 and out == ""
    assert err.strip() == (
        "cts: refused, nothing moved: dx_mm=305.000 outside the X mover stroke [-50, 300] mm "
        "(theta 0 deg)"
    )


def test_jog_into_the_parent_pylon_is_refused_with_no_motion(capsys):
    # From park (dx 275, y -10) to dx 25, y +30: the store ends up in the pylon.
    code, out, err = run(
        capsys,
        "jog",
        "--theta",
        "0",
        "--driver",
        "sim:inf",
        "--home",
        "--dx",
        "-250",
        "--dyf",
        "40",
        "--dym",
        "40",
    )
    assert code == 3 and out == ""
    assert "refused, nothing moved" in err and "collides with parent" in err


def test_jog_beyond_the_rail_travel_is_refused(capsys):
    code, _, err = run(
        capsys,
        "jog",
        "--theta",
        "0",
        "--driver",
        "sim:inf",
        "--home",
        "--dyf",
        "-60",
        "--dym",
        "60",
    )
    assert code == 3 and "would slide" in err


def test_jog_without_reference_fails_cleanly(capsys):
    code, _, err = run(capsys, "jog", "--theta", "0", "--driver", "sim:inf", "--dx", "1")
    assert code == 1 and "not referenced" in err and "Traceback" not in err


@pytest.mark.parametrize("spec", ["bogus", "sim:fast", "serial:"])
def test_bad_driver_spec_is_invalid_input(capsys, spec):
    code, _, err = run(capsys, "status", "--driver", spec)
    assert code == 2 and err.startswith("cts: driver") and len(err.splitlines()) == 1


def test_unreachable_port_is_a_run_failure(capsys):
    code, _, err = run(capsys, "status", "--driver", "serial:/nonexistent/tty")
    assert code == 1 and "/nonexistent/tty" in err and len(err.splitlines()) == 1


def test_sim_firmware_needs_a_virtual_can_driver(capsys):
    code, _, err = run(capsys, "status", "--driver", "sim", "--sim-firmware")
    assert code == 2 and "can:virtual:CHANNEL" in err


def test_can_with_in_process_firmware(capsys):
    code, out, _ = run(
        capsys, "home", "--driver", "can:virtual:cli-test-home", "--sim-firmware", "--json"
    )
    assert code in (0, None) and json.loads(out)["state"] == "IDLE"


def test_firmware_sim_serial_prints_the_pty_path_first_and_serves_it():
    proc = subprocess.Popen(
        [sys.executable, "-m", "campaign", "firmware-sim", "--serial"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/")
        done = subprocess.run(
            [sys.executable, "-m", "campaign", "status", "--driver", f"serial:{path}", "--json"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert done.returncode == 0, done.stderr
        assert json.loads(done.stdout)["state"] == "UNREFERENCED"
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_status_beside_a_campaign_is_an_observer_and_sends_nothing_but_status(capsys):
    """Issue 23 #18: over TCP a second `cts status` is an observer: it shows the rig
    read-only while the campaign's host keeps the role, its numbering undisturbed."""
    from backends import start

    from cts_core.steps import StepTargets

    campaign = start("serial-tcp", scale=50.0)  # the controller: homed, heartbeat running
    try:
        moves_before = list(campaign.device.model.moves_started)
        received_before = len(campaign.device.received)
        spec = f"serial:socket://127.0.0.1:{campaign.server.port}"
        code, out, err = run(capsys, "status", "--driver", spec, "--json")
        assert code in (0, None), err
        assert "another host controls this rig" in err and "read-only" in err
        assert json.loads(out)["state"] == "IDLE"
        assert len(campaign.device.received) == received_before  # no acting command
        assert campaign.device.model.moves_started == moves_before
        # The campaign's host goes on with its own numbering: nothing was stale.
        campaign.driver.move_to(StepTargets(3000, 0, 0)).wait(timeout_s=30)
        assert campaign.device.model.moves_started[-1] == (3000, 0, 0)
    finally:
        campaign.close()
