"""Ground-truth logs: a CSV of the true state, or a .tlog of sent MAVLink.

Both are written to ``FILE.part`` and moved onto ``FILE`` with ``os.replace``
when the stub stops, so a reader never sees a half-written log under the
final name (a killed stub leaves only the ``.part``).

The .tlog is the standard pymavlink/MAVProxy format (each packet preceded by
a big-endian uint64 of microseconds since the Unix epoch; the stub stamps it
with start wall time + simulated time) and ``mavlogdump.py`` reads it.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

from companion.model import STATE_NAMES

__all__ = ["CSV_COLUMNS", "CsvLog", "TLog", "open_log"]

CSV_COLUMNS = ("t",) + STATE_NAMES + ("u_cmd_x", "u_cmd_y", "a_x", "a_y", "d_x", "d_y", "mode", "armed")


class _AtomicFile:
    def __init__(self, path, mode: str):
        self.path = Path(path)
        self.tmp = self.path.with_name(self.path.name + ".part")
        self._f = open(self.tmp, mode)

    def close(self) -> None:
        if self._f is None:
            return
        self._f.flush()
        os.fsync(self._f.fileno())
        self._f.close()
        self._f = None
        os.replace(self.tmp, self.path)

    def discard(self) -> None:
        """Close and delete the partial file (the stub did not really run)."""
        if self._f is not None:
            self._f.close()
            self._f = None
        try:
            os.unlink(self.tmp)
        except FileNotFoundError:
            pass


class CsvLog(_AtomicFile):
    """One row per logged physics step: ``CSV_COLUMNS``."""

    def __init__(self, path):
        super().__init__(path, "w")
        self._f.write(",".join(CSV_COLUMNS) + "\n")

    def row(self, t, state, u_cmd, accel, dist, mode: str, armed: bool) -> None:
        nums = [t, *state, u_cmd[0], u_cmd[1], accel[0], accel[1], dist[0], dist[1]]
        self._f.write(",".join(f"{v:.9g}" for v in nums) + f",{mode},{int(armed)}\n")


class TLog(_AtomicFile):
    """Timestamped raw MAVLink packets (``write(buf)`` is the pymavlink file hook)."""

    def __init__(self, path, clock):
        super().__init__(path, "wb")
        self._clock = clock   # () -> unix time [s] of the packet

    def write(self, buf: bytes) -> None:
        self._f.write(struct.pack(">Q", int(self._clock() * 1e6)) + bytes(buf))


def open_log(path, clock):
    """A CsvLog for ``*.csv``, a TLog for ``*.tlog``; ValueError otherwise."""
    p = Path(path)
    if p.suffix == ".csv":
        return CsvLog(p)
    if p.suffix == ".tlog":
        return TLog(p, clock)
    raise ValueError(f"--log {path}: the file name must end in .csv or .tlog")
