"""Every command that writes a log runs under the signal machine (issue 26, item 3).

A real SIGINT inside `cts calibrate pots`'s writes #5, #13 and #21 tore the record being
written: the project's reader read 37 of 63,436 bytes, both readers raised an LZ4
RuntimeError and a `.partial` was left. Now the signal is taken after the write, the
command stops, its log is finished, and it says so in one line (exit 1).
"""

from __future__ import annotations

import signal

import pytest
from signal_support import INT, TERM, Injector, injecting

from campaign.cli import main
from campaign.interrupts import MACHINE
from campaign.log.reader import read_log
from campaign.log.writer import LogWriter

POTS = ["calibrate", "pots", "--driver", "sim:inf", "--axis", "dx", "--points", "3"]
POTS += ["--samples", "3", "--settle-s", "0"]


def standard_messages(path) -> int:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return sum(1 for _ in make_reader(f).iter_messages())


@pytest.mark.parametrize(
    ("plan", "said"),
    [
        ({5: [INT]}, "Ctrl-C: stopped"),
        ({13: [INT]}, "Ctrl-C: stopped"),
        ({21: [INT]}, "Ctrl-C: stopped"),
        ({21: [TERM]}, "SIGTERM: stopped"),
        ({13: [INT, INT], 14: [INT]}, "Ctrl-C: stopped"),  # more while it stops: ignored
        ({13: [signal.SIGHUP]}, "SIGHUP (the terminal closed): stopped"),
    ],
    ids=["int-5", "int-13", "int-21", "term-21", "int-int-int", "hup"],
)
def test_a_signal_inside_any_write_of_calibrate_pots_leaves_a_finished_log(
    tmp_path, monkeypatch, capsys, plan, said
):
    log = tmp_path / "pots.mcap"
    with injecting(monkeypatch, Injector(plan)) as injector:
        with pytest.raises(SystemExit) as info:
            main([*POTS, "--log", str(log), "--plot", str(tmp_path / "p.png")])
    err = capsys.readouterr().err
    assert info.value.code == 1 and len(injector.events) >= max(plan)
    assert err == (
        f"cts: cts calibrate pots: {said}; the movers are stopped; its log {log} is finished\n"
    )
    raw = read_log(log)
    assert raw.complete and not raw.lost, raw.recovery_note
    assert standard_messages(log) == sum(len(m) for m in raw.messages.values())
    assert not (tmp_path / "pots.mcap.partial").exists()


def test_calibrate_pots_without_a_signal_is_as_before(tmp_path, capsys):
    log = tmp_path / "pots.mcap"
    with pytest.raises(SystemExit) as info:
        main([*POTS, "--log", str(log), "--plot", str(tmp_path / "p.png")])
    assert (info.value.code or 0) == 0
    assert f"log {log}" in capsys.readouterr().err and read_log(log).complete


def test_a_log_written_outside_the_machine_under_the_command_line_is_refused(tmp_path):
    """A new command that forgot `log_command` fails at its first test, not in a tunnel."""
    MACHINE.logs_need_it = True
    try:
        with pytest.raises(RuntimeError, match="log_command"):
            LogWriter(tmp_path / "x.mcap")
        with MACHINE.installed(asks=False):
            LogWriter(tmp_path / "y.mcap").close()
    finally:
        MACHINE.logs_need_it = False
    assert not (tmp_path / "x.mcap").exists() and read_log(tmp_path / "y.mcap").complete
