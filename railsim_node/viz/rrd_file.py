"""Writing an .rrd file through rerun's FileSink without ever hanging on a full disk.

rerun-sdk 0.41 writes a FileSink from its own thread. When a write fails (a full disk), that
thread logs "No space left on device" and stops; from then on a flush either fails ("File-writer
thread shut down prematurely") or waits until its timeout, and whatever drops the recording
stream (its disconnect, its garbage collection, rerun's own handler at the interpreter's exit)
waits forever. Measured here: a first batch of 1.6 MB onto a disk with 1.1 MB free hung
`railsim simulate` for good. Two defences:

- `DiskRoom`: a batch is logged only while the disk has room for twice what it will take
  (learnt per item from the batches before it) and for the file's footer; otherwise the run
  stops with ENOSPC naming the file, while rerun can still close the file whole.
- `flush_to_file`: when rerun's writer failed anyway (a first batch larger than the reserve,
  another process filling the disk), that is found within FLUSH_POLL_S of the flush on a full
  disk, raised as an OSError naming the file, and the stream is kept (`is_stuck`) so that nothing
  drops it. A process that holds such a stream ends with os._exit (`exit_now_if_stuck`): the
  data before the failed batch stays readable in the file, without its footer.
"""

from __future__ import annotations

import errno
import os
import sys
import time
from pathlib import Path

import rerun as rr

FLUSH_TIMEOUT_S = 120.0  # a file writer that has not written a batch by then is stuck: an error, not a hang
FLUSH_POLL_S = 0.25  # how soon a writer that failed on a full disk is noticed
FULL_DISK_BYTES = 64 << 10  # less than this free: the writer's wait is a full disk, not a slow encoder

# The streams whose writer failed. Process-wide on purpose: what they would hang is the
# process's own exit, so they must outlive every object that logged to them.
_STUCK: list[rr.RecordingStream] = []


def free_bytes(path: Path) -> int:
    st = os.statvfs(Path(path).parent)
    return st.f_bavail * st.f_frsize


def write_error(path: Path | None, exc: Exception) -> OSError:
    """rerun's file writer stopped: the one line to say, naming the file (and a full disk as such)."""
    if path is not None:
        try:
            if free_bytes(path) < DiskRoom.MIN_RESERVE_BYTES:
                return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        except OSError:
            pass
    return OSError(errno.EIO, f"rerun could not write it ({exc})", str(path))


def flush_to_file(rec: rr.RecordingStream, path: Path) -> None:
    """Wait until rerun's file writer has written everything logged so far, in short polls: a
    poll that times out on a full disk, or a writer that shut down, is a failed write."""
    deadline = time.monotonic() + FLUSH_TIMEOUT_S
    while True:
        try:
            rec.flush(timeout_sec=FLUSH_POLL_S)
            return
        except RuntimeError as exc:  # rerun-sdk 0.41: "Flush timed out ..." or "... shut down prematurely"
            slow = "timed out" in str(exc) and time.monotonic() < deadline
            if slow and free_bytes(path) >= FULL_DISK_BYTES:
                continue
            _STUCK.append(rec)
            raise write_error(path, exc) from None


def is_stuck(rec: rr.RecordingStream) -> bool:
    """rerun's writer failed on this stream: it must not be flushed, disconnected or dropped."""
    return any(r is rec for r in _STUCK)


def exit_now_if_stuck(code: int) -> None:
    """End the process with `code` at once when a stream's writer failed (see the module's text);
    otherwise return, and the interpreter ends as usual."""
    if _STUCK:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


class DiskRoom:
    """Room on the disk for the next batch of an .rrd, checked before it is logged: twice the
    batch's items times the most bytes an item of its kind took so far (a kind not seen yet:
    twice the largest batch), at least MIN_RESERVE_BYTES, plus FOOTER_FRACTION of the file for
    the footer rerun writes at the close (its chunk manifest, measured at 6.7 % of a file of 100
    small chunks and 1.7 % of one of 1000; a few chunks' footer is a few kB, within the minimum)."""

    MIN_RESERVE_BYTES = 1 << 20
    FOOTER_FRACTION = 0.1

    def __init__(self, path: Path):
        self.path = Path(path)
        self.size = 0
        self.largest_batch = 0
        self.bytes_per_item: dict[str, float] = {}

    def check(self, kind: str = "batch", items: int = 1) -> None:
        rate = self.bytes_per_item.get(kind)
        batch = self.largest_batch if rate is None else rate * items
        need = int(max(self.MIN_RESERVE_BYTES, 2 * batch) + self.FOOTER_FRACTION * self.size)
        free = free_bytes(self.path)
        if free < need:
            raise OSError(errno.ENOSPC, f"{os.strerror(errno.ENOSPC)} ({free} bytes free, a batch needs up to "
                                        f"{need})", str(self.path))

    def grown(self, kind: str = "batch", items: int = 1) -> None:
        """After a batch of `items` of `kind` is flushed: how much it took."""
        size = self.path.stat().st_size if self.path.exists() else 0
        batch = size - self.size
        self.largest_batch = max(self.largest_batch, batch)
        self.bytes_per_item[kind] = max(self.bytes_per_item.get(kind, 0.0), batch / max(items, 1))
        self.size = size
