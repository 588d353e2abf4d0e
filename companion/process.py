"""Stopping a child process we started (the demo's SITL and companion, tests, benches)."""

from __future__ import annotations

import signal
import subprocess

__all__ = ["stop_process"]


def stop_process(proc: subprocess.Popen | None, timeout: float = 5.0) -> int | None:
    """SIGTERM the process (by its PID), SIGKILL it if it has not exited within ``timeout`` s.

    Both programs here stop cleanly on SIGTERM (closing logs and sending a last zero setpoint), so
    the kill is only the fallback.  Returns the exit code (None for no process).
    """
    if proc is None:
        return None
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout)
    return proc.returncode
