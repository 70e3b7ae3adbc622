"""Build the rerun scene of `railsim simulate --rrd` from an MCAP recording instead of a live run."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .recording_data import RecordingData, RecordingDataError, load_recording
from .scene import Outputs, Scene, SceneGeometry, SceneSettings

BATCH_FRAMES = 200  # frames per send_columns batch


def rrd_from_recording(mcap_path: str | Path, rrd_path: str | Path, *, settings: SceneSettings | None = None,
                       data: RecordingData | None = None) -> tuple[int, int]:
    """Write the scene of `mcap_path` to `rrd_path`. Returns (frames, samples) logged."""
    data = data or load_recording(mcap_path)
    if data.frames is None or len(data.frames) == 0:
        raise RecordingDataError(f"{mcap_path}: no track snapshots (/railsim/track/rail_profile); "
                                 f"record with output.field_rate_hz > 0 and that topic enabled")
    geometry = SceneGeometry.from_scenario(data.scenario, observed_sleepers=data.observed_sleepers)
    scene = Scene(geometry, Outputs(save_path=Path(rrd_path)), settings)
    try:
        fr, se = data.frames, data.series
        for lo in range(0, len(fr), BATCH_FRAMES):
            scene.log_frames(fr.take(np.arange(lo, min(lo + BATCH_FRAMES, len(fr)))))
        scene.log_series(se)
    finally:
        scene.close()
    return scene.frames_logged, scene.samples_logged
