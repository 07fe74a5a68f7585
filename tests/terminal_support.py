"""An operator at a real terminal: a child process on a pseudo-terminal that is its
controlling terminal, driven as a person types (lines, Ctrl-C)."""

import fcntl
import os
import pty
import select
import subprocess
import termios
import time


def _controlling_terminal():
    """In the child: the pseudo-terminal (its stdin) becomes its controlling terminal, so
    that a Ctrl-C typed there is the terminal's SIGINT to it, as at a real console."""
    fcntl.ioctl(0, termios.TIOCSCTTY, 0)


class Terminal:
    """A child process on a pseudo-terminal; `expect` waits for text, `send` types a line,
    `ctrl_c` types Ctrl-C (the terminal sends the SIGINT, as to an operator's cts)."""

    def __init__(self, args, cwd):
        self.master, slave = pty.openpty()
        self.proc = subprocess.Popen(
            args,
            stdin=slave,
            stdout=slave,
            stderr=slave,
            cwd=cwd,
            close_fds=True,
            start_new_session=True,
            preexec_fn=_controlling_terminal,
        )
        os.close(slave)
        self.seen = ""
        self.shown = ""  # everything the terminal showed

    def ctrl_c(self):
        os.write(self.master, b"\x03")

    def expect(self, text, timeout_s=60.0):
        deadline = time.monotonic() + timeout_s
        while text not in self.seen:
            left = deadline - time.monotonic()
            assert left > 0, f"timed out waiting for {text!r}; screen so far:\n{self.seen[-2000:]}"
            ready, _, _ = select.select([self.master], [], [], min(left, 0.5))
            if ready:
                try:
                    chunk = os.read(self.master, 65536).decode(errors="replace")
                    self.seen += chunk
                    self.shown += chunk
                except OSError:  # the child closed the terminal
                    break
        assert text in self.seen, f"{text!r} never appeared:\n{self.seen[-2000:]}"
        # Consume up to the match, so the next expect looks at new output only.
        self.seen = self.seen[self.seen.index(text) + len(text) :]

    def send(self, line):
        # Only after the prompt is on the screen: cts throws away what was typed before it.
        os.write(self.master, (line + "\n").encode())

    def wait(self, timeout_s=60.0):
        """The exit code, reading what the child shows meanwhile (a terminal nobody reads
        would block its writes, and with them the campaign)."""
        deadline = time.monotonic() + timeout_s
        try:
            while self.proc.poll() is None:
                assert time.monotonic() < deadline, f"still running:\n{self.seen[-2000:]}"
                ready, _, _ = select.select([self.master], [], [], 0.2)
                if ready:
                    try:
                        chunk = os.read(self.master, 65536).decode(errors="replace")
                    except OSError:  # the child closed the terminal
                        return self.proc.wait(timeout=max(deadline - time.monotonic(), 1))
                    self.seen += chunk
                    self.shown += chunk
            return self.proc.returncode
        finally:
            os.close(self.master)
