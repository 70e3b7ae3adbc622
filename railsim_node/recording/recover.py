"""Rewriting a truncated recording (no summary, e.g. after SIGKILL) into a complete one."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from .reader import Recording, RecordingReadError
from .writer import BagWriter


@dataclass
class RecoverResult:
    path: Path
    messages: int
    start_ns: int | None
    end_ns: int | None
    was_complete: bool
    reason: str


def recover(src: str | Path, dst: str | Path | None = None, *, compression: str = "zstd") -> RecoverResult:
    """Copy everything readable from `src` (topics, metadata, attachments, messages up to the last complete
    chunk) into a complete file: `dst`, or `src` itself (through a temporary file) if None."""
    src = Path(src)
    rec = Recording(src)
    target = Path(dst) if dst is not None else src
    tmp = target.with_name(target.name + ".recover-tmp")
    metadata = {name: data for name, data in rec.metadata.items() if name != "rosbag2"}
    bag = BagWriter(tmp, compression=compression, metadata=metadata, storage_name=target.name)
    try:
        for info in rec.topics.values():
            if not info.type_name:
                raise RecordingReadError(f"{src}: topic {info.topic} has no schema; cannot recover it")
            bag.add_topic(info.topic, info.type_name, definition=info.definition,
                          type_hash=info.type_hash, qos_yaml=info.qos_yaml)
        for a in rec.attachments:  # e.g. a train passage's ground_truth.csv
            bag.add_attachment(a.name, a.data, a.media_type, a.log_time)
        for m in rec.messages():
            bag.write(m.topic, m.data, m.log_time, m.publish_time)
        bag.close()
    except BaseException:
        bag.close()
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, target)
    return RecoverResult(target, bag.message_count, bag.start_ns, bag.end_ns, rec.complete, rec.truncated_reason)
