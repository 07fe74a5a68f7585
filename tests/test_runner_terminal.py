"""A scripted operator at a real terminal (a pseudo-terminal) answers every prompt of `cts run`."""

import os
import pty
import select
import subprocess
import sys
import time

from runner_support import write_matrix

from campaign.log.reader import read_log


class Terminal:
    """A child process on a pseudo-terminal; `expect` waits for text, `send` types a line."""

    def __init__(self, args, cwd):
        self.master, slave = pty.openpty()
        self.proc = subprocess.Popen(
            args, stdin=slave, stdout=slave, stderr=slave, cwd=cwd, close_fds=True
        )
        os.close(slave)
        self.seen = ""

    def expect(self, text, timeout_s=60.0):
        deadline = time.monotonic() + timeout_s
        while text not in self.seen:
            left = deadline - time.monotonic()
            assert left > 0, f"timed out waiting for {text!r}; screen so far:\n{self.seen[-2000:]}"
            ready, _, _ = select.select([self.master], [], [], min(left, 0.5))
            if ready:
                try:
                    self.seen += os.read(self.master, 65536).decode(errors="replace")
                except OSError:  # the child closed the terminal
                    break
        assert text in self.seen, f"{text!r} never appeared:\n{self.seen[-2000:]}"
        # Consume up to the match, so the next expect looks at new output only.
        self.seen = self.seen[self.seen.index(text) + len(text) :]

    def send(self, line):
        os.write(self.master, (line + "\n").encode())

    def wait(self, timeout_s=60.0):
        try:
            return self.proc.wait(timeout=timeout_s)
        finally:
            os.close(self.master)


def test_operator_answers_every_prompt_on_a_terminal(tmp_path):
    matrix = write_matrix(tmp_path)
    log = tmp_path / "session.mcap"
    term = Terminal(
        [sys.executable, "-m", "campaign", "run", str(matrix), "--driver", "sim:inf", "--log", str(log),
         "--operator", "alice"],
        cwd=tmp_path,
    )  # fmt: skip
    term.expect("Home them now? [y/n]")
    term.send("y")
    term.expect("Press Enter when done")  # R1: mount theta 0, set Mach 0.8
    term.send("")
    term.expect("[a]ccept (Enter), [r]epeat, [s]kip, [n]ote, a[b]ort?")  # R1 point 1
    term.send("n")
    term.expect("note:")
    term.send("transition looked rough")
    term.expect("a[b]ort?")
    term.send("")  # accept
    term.expect("a[b]ort?")  # R1 point 2
    term.send("r")
    term.expect("attempt 2")
    term.expect("a[b]ort?")
    term.send("a")
    term.expect("a[b]ort?")  # R1 point 3
    term.send("maybe")
    term.expect("'maybe' is not one of a, r, s, n, b")
    term.send("s")
    term.expect("Stop the tunnel and change the sting tip at theta = 4 deg")
    term.send("")
    term.expect("a[b]ort?")  # R2 point 1
    term.send("b")
    assert term.wait() == 1

    points = read_log(log).decode("/cts/point")
    assert [(p["run"], p["index"], p["decision"]) for p in points] == [
        ("R1", 1, "accepted"), ("R1", 2, "repeated"), ("R1", 2, "accepted"),
        ("R1", 3, "skipped"), ("R2", 1, "aborted"),
    ]  # fmt: skip
    assert points[0]["note"] == "transition looked rough"
    assert {p["operator"] for p in points} == {"alice"}
    conditions = read_log(log).decode("/cts/conditions")
    assert [(c["run"], c["theta_deg"], c["operator"]) for c in conditions] == [
        ("R1", 0.0, "alice"),
        ("R2", 4.0, "alice"),
    ]
    assert read_log(log).complete
