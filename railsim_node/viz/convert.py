"""Build the rerun scene of `railsim simulate --rrd` from an MCAP recording instead of a live run."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .recording_data import RecordingData, RecordingDataError, load_recording
from .scene import Outputs, Scene, SceneGeometry, SceneSettings

BATCH_FRAMES = 200  # frames per send_columns batch


def rrd_from_recording(mcap_path: str | Path, rrd_path: str | Path, *, settings: SceneSettings | None = None,
                       data: RecordingData | None = None) -> tuple[int, int]:
    """Write the scene of `mcap_path` to `rrd_path`. Returns (frames, samples) logged.

    A recording with wayside instruments and no track snapshots (a train's passage) gets the
    passage's view instead (`passage_scene.py`): (wheel frames, signal samples) logged."""
    if data is None and _is_passage(mcap_path):
        return _passage_rrd(mcap_path, rrd_path, settings or SceneSettings())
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


def _is_passage(mcap_path: str | Path) -> bool:
    from .passage_data import recording_contents

    contents = recording_contents(mcap_path)
    return contents.instruments and not contents.track_snapshots


def _passage_rrd(mcap_path: str | Path, rrd_path: str | Path, settings: SceneSettings) -> tuple[int, int]:
    from .passage_data import load_passage
    from .passage_scene import PassageSceneSettings, rrd_from_passage

    passage = PassageSceneSettings(scale=settings.scale, plots=settings.plots)
    scene = rrd_from_passage(load_passage(mcap_path, bin_s=passage.signal_bin_s), rrd_path, passage)
    return scene.wheel_rows, scene.signal_samples
