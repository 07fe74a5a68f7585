"""The command line's output as a user meets it: the version, and tables that are never cut."""

import subprocess
import sys

import pytest

from campaign import __version__
from campaign.cli import main


def run(capsys, *args):
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    return info.value.code or 0, out, err


def test_version_prints_the_version_and_exits_0(capsys):
    code, out, err = run(capsys, "--version")
    assert (code, out, err) == (0, f"cts {__version__}\n", "")


def test_version_is_one_line_from_the_installed_command():
    done = subprocess.run(
        [sys.executable, "-m", "campaign", "--version"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0 and done.stdout == f"cts {__version__}\n", done.stderr
