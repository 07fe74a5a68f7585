"""Helper processes never import from the current directory (issue 26, item 13).

`python -m` puts the current directory first on sys.path: a `foxglove.py` (or a
`campaign/`) beside the operator's matrix would run inside the live view's server.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from campaign.log.live import LiveView

TRAP = """\
from pathlib import Path
Path({marker!r}).write_text("imported from the current directory")
raise SystemExit("a planted module ran")
"""


def test_the_live_view_server_never_imports_from_the_current_directory(tmp_path, monkeypatch):
    pytest.importorskip("foxglove")
    marker = tmp_path / "ran.txt"
    for name in ("foxglove.py", "json.py", "marshal.py"):
        (tmp_path / name).write_text(TRAP.format(marker=str(marker)))
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("PYTHONPATH", ".:" + str(tmp_path))  # relative and absolute: both cwd
    with LiveView("127.0.0.1", 0) as view:
        assert view.port > 0
    assert not marker.exists()


def test_the_server_command_is_isolated_and_names_no_relative_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend("relative/folder")
    from campaign.log.live import server_command

    command = server_command("127.0.0.1", 8765)
    assert command[1:3] == ["-I", "-c"]
    import json

    path = json.loads(command[4])
    assert str(tmp_path) not in path and "relative/folder" not in path and "" not in path
    assert Path(path[-1], "campaign", "log", "live.py").is_file()
