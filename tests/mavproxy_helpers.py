"""MAVProxy (the ground station from PyPI) as a separate process with its console on a pipe.

Tests type commands into its stdin and wait for lines on its stdout; the process is killed by PID
when the context ends.
"""

from __future__ import annotations

import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

MAVPROXY = Path(sys.executable).parent / "mavproxy.py"


class Mavproxy:
    """``with Mavproxy(["--master", url, ...], cwd) as gcs: gcs.send("mode GUIDED"); gcs.wait("GUIDED", 5)``."""

    def __init__(self, args, cwd):
        self.proc = subprocess.Popen([sys.executable, str(MAVPROXY), "--nodtr", *map(str, args)], cwd=cwd,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, bufsize=1)
        self.seen: list[str] = []
        self._lines: queue.Queue = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in iter(self.proc.stdout.readline, ""):
            self._lines.put(line.rstrip())
        self._lines.put(None)

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def wait(self, needle: str, timeout: float) -> bool:
        """True once a console line contains ``needle``; False after ``timeout`` s or if MAVProxy exits."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self._lines.get(timeout=0.2)
            except queue.Empty:
                continue
            if line is None:
                return False
            self.seen.append(line)
            if needle in line:
                return True
        return False

    def transcript(self) -> str:
        return "\n".join(self.seen)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
