"""rerun's allocator, set up before rerun is loaded (no rerun import here, on purpose).

rerun's Rust side allocates with mimalloc, which by default keeps the pages it frees mapped for
a while (its purge delay) to reuse them. For the saved view of a long run that retention was most
of the node's anonymous memory: the 3D view alone, dt 1e-5, one .rrd, held 467-508 MB with the
default and 219-249 MB with MIMALLOC_PURGE_DELAY=0 (`benchmarks/soak_node.py --no-record`,
docs/performance.md "What grew with split files"), at a CPU cost per simulated second of perhaps a few per
cent, which the loaded soaks could not tell more precisely. mimalloc
reads its options once, when rerun's library loads, so the entry points call this first; a value
the user has set wins.
"""

from __future__ import annotations

import os

RERUN_ALLOCATOR_ENV = {"MIMALLOC_PURGE_DELAY": "0"}  # give freed pages back to the system at once


def configure_rerun_allocator() -> None:
    """Set RERUN_ALLOCATOR_ENV in this process's environment where the user has not: call before
    anything imports rerun (later calls change nothing in a loaded mimalloc)."""
    for name, value in RERUN_ALLOCATOR_ENV.items():
        os.environ.setdefault(name, value)
