"""The .rrd writer's room on the disk (viz/rrd_file.py): a batch is refused before rerun's writer
could meet a full disk, sized by what a batch of its kind took before."""

from __future__ import annotations

import errno

import pytest

from railsim_node.viz import rrd_file
from railsim_node.viz.rrd_file import DiskRoom


def _room_after_one_batch(tmp_path, monkeypatch, free: int) -> DiskRoom:
    """A room that has seen one batch of 100 frames take 10 kB, on a disk with `free` bytes."""
    path = tmp_path / "run.rrd"
    room = DiskRoom(path)
    path.write_bytes(bytes(10_000))
    room.grown("frames", 100)
    monkeypatch.setattr(rrd_file, "free_bytes", lambda _path: free)
    monkeypatch.setattr(DiskRoom, "MIN_RESERVE_BYTES", 1000)
    return room


def test_a_batch_of_more_items_than_before_needs_room_for_its_own_size(tmp_path, monkeypatch):
    room = _room_after_one_batch(tmp_path, monkeypatch, free=45_000)
    room.check("frames", 100)  # 2 x 10 kB + the footer's 1 kB
    room.check("frames", 200)  # 40 kB + 1 kB
    with pytest.raises(OSError) as err:
        room.check("frames", 300)  # 60 kB: twice the largest batch so far would have let it through
    assert err.value.errno == errno.ENOSPC and err.value.filename == str(tmp_path / "run.rrd")
    assert "45000 bytes free" in str(err.value)


def test_a_kind_not_seen_yet_needs_twice_the_largest_batch(tmp_path, monkeypatch):
    room = _room_after_one_batch(tmp_path, monkeypatch, free=20_999)
    with pytest.raises(OSError):
        room.check("samples", 1)  # 2 x 10 kB + the footer's 1 kB
    monkeypatch.setattr(rrd_file, "free_bytes", lambda _path: 21_000)
    room.check("samples", 1)


def test_a_writer_that_failed_is_reported_at_once_and_kept(tmp_path, monkeypatch):
    """A flush that times out on a full disk is the writer's failure: an ENOSPC naming the file
    after one poll (not FLUSH_TIMEOUT_S later), and the stream is kept from being dropped."""
    class TimesOut:
        def flush(self, timeout_sec):
            raise RuntimeError("Flush timed out - not all log messages were sent")

    rec = TimesOut()
    monkeypatch.setattr(rrd_file, "free_bytes", lambda _path: 0)
    monkeypatch.setattr(rrd_file, "_STUCK", [])
    with pytest.raises(OSError) as err:
        rrd_file.flush_to_file(rec, tmp_path / "run.rrd")
    assert err.value.errno == errno.ENOSPC and err.value.filename == str(tmp_path / "run.rrd")
    assert rrd_file.is_stuck(rec) and not rrd_file.is_stuck(TimesOut())


def test_a_slow_flush_on_a_disk_with_room_is_waited_for(tmp_path, monkeypatch):
    class Slow:
        polls = 0

        def flush(self, timeout_sec):
            self.polls += 1
            if self.polls < 3:
                raise RuntimeError("Flush timed out - not all log messages were sent")

    rec = Slow()
    monkeypatch.setattr(rrd_file, "free_bytes", lambda _path: 1 << 30)
    monkeypatch.setattr(rrd_file, "_STUCK", [])
    rrd_file.flush_to_file(rec, tmp_path / "run.rrd")
    assert rec.polls == 3 and not rrd_file.is_stuck(rec)

