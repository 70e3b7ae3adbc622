"""`railsim report FILE.mcap -o DIR`: PNG plots of a run like the paper's Fig. 4-7 and, for a recording
with wayside instruments (a train's passage), the train report and the instrument signals."""

from __future__ import annotations

from pathlib import Path

from .numbers import non_negative_real
from .outputs import add_overwrite_argument, check_directory_output


def register(sub) -> None:
    p = sub.add_parser("report", help="PNG plots of a recording like the paper's Fig. 4-7 (matplotlib)")
    p.add_argument("recording", type=Path, help="MCAP file written by `railsim simulate --mcap` or the node")
    p.add_argument("-o", "--output", type=Path, required=True, help="directory for the PNGs")
    p.add_argument("--zoom-ms", type=non_negative_real("--zoom-ms"), default=6.0,
                   help="half width of the impact close-up around the force peak, ms (0: none; default 6)")
    add_overwrite_argument(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..viz.passage_data import load_passage, recording_contents
    from ..viz.passage_report import PASSAGE_PNG_NAMES, REPORT_BINS, make_passage_report
    from ..viz.recording_data import load_recording
    from ..viz.report import PNG_NAMES, make_report
    from .view import one_line_errors

    with one_line_errors():
        contents = recording_contents(args.recording)
    # The paper's figures need the per-wheel samples; a passage (instruments only) has none. A file
    # with neither goes to load_recording, which names what is missing.
    paper = contents.wheel_series or not contents.instruments
    names = (PNG_NAMES if paper else ()) + (PASSAGE_PNG_NAMES if contents.instruments else ())
    check_directory_output("-o", args.output, [f"{n}.png" for n in names], [args.recording],
                           overwrite=args.overwrite)
    paths = []
    with one_line_errors():
        title = args.recording.name
        if paper:
            data = load_recording(args.recording, with_frames=False)
            title = f"{data.scenario.name}: {args.recording.name}"
            paths += make_report(data.series, args.output, observed_sleepers=data.observed_sleepers,
                                 title=title, zoom_half_s=args.zoom_ms * 1e-3).paths
        if contents.instruments:
            passage = load_passage(args.recording, n_bins=REPORT_BINS)
            title = f"{passage.scenario.name}: {args.recording.name}"
            paths += make_passage_report(passage, args.output, title=title).paths
    for p in paths:
        print(p)
    return 0
