"""The end of a `railsim simulate` run, one-window or passage: the printed summary, the summary
JSON, the one line of a failed write and the exit code (shared by simulate.py and passage_run.py,
which do not import each other)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .outputs import commit, partial_path


def report_end(summary: dict, failed_note: str = "the outputs hold the run up to there",
               interrupted_note: str = "the outputs hold the run up to there", failed_code: int = 1) -> int:
    """Print the summary, and one line on stderr after a solver failure or a signal; the exit code
    (`failed_code` after a solver failure)."""
    print(format_summary(summary))
    if "error" in summary:
        print(f"railsim simulate: error: {summary['error']} (at sim time {summary['failed_at_s']:.6f} s; "
              f"{failed_note})", file=sys.stderr)
        return failed_code
    if "interrupted" in summary:
        print(f"railsim simulate: interrupted at sim time {summary['sim_time_s']:.6f} s; {interrupted_note}",
              file=sys.stderr)
        return 130
    return 0


def write_summary(summary: dict, path: Path) -> None:
    """The summary JSON; says "status": "failed" (with "error" and "failed_at_s") after a solver
    failure, "interrupted" after a signal, else "complete"."""
    status = "failed" if "error" in summary else "interrupted" if "interrupted" in summary else "complete"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = partial_path(path)
    tmp.write_text(json.dumps({"status": status, **summary}, indent=2) + "\n")
    commit(tmp, path)


def write_failure(exc: OSError, args) -> str:
    """One line: the file that could not be written, why, and what is left of it."""
    name = Path(exc.filename) if exc.filename else None
    option = next((o for o, p in (("--mcap", args.mcap), ("--rrd", args.rrd))
                   if p and name in (p, partial_path(p))), "output")
    left = f"; what was written is in {name}" if name and name.exists() else ""
    if left and option == "--mcap":
        left += f" (`railsim recover {name} -o {args.mcap}` completes it)"
    return f"{option} {name or ''}: {exc.strerror or exc}{left}"


def format_summary(s: dict) -> str:
    if s.get("mode") == "passage":
        lines = format_passage_lines(s)
    else:
        lines = _core_lines(s)
    if "instruments" in s:
        from ..instruments.report import detector_lines
        lines += detector_lines(s["instruments"])
    return "\n".join(lines)


def _core_lines(s: dict) -> list[str]:
    return [
        f"scenario {s['scenario']}: {s['sim_time_s']:.4f} s simulated in {s['wall_time_s']:.2f} s "
        f"(real-time factor {s['real_time_factor']:.3f}, {s['steps']} steps of {s['dt_s']:g} s)",
        f"  static wheel load      {s['static_wheel_load_n'] / 1e3:9.2f} kN",
        f"  peak contact force     {s['peak_contact_force_n'] / 1e3:9.2f} kN at {s['peak_contact_force_time_s']:.5f} s",
        f"  longest contact loss   {s['longest_contact_loss_s'] * 1e3:9.3f} ms",
        f"  peak sleeper accel.    {s['peak_sleeper_acceleration_g']:9.1f} g",
        f"  rail deflection        {s['static_rail_deflection_m'] * 1e3:9.3f} mm static, "
        f"{s['peak_rail_deflection_m'] * 1e3:.3f} mm peak",
    ]


def format_passage_lines(s: dict) -> list[str]:
    lines = [f"train passage {s['scenario']}: {s['n_wheels']} wheels in {s['n_groups']} groups, {s['sim_time_s']:.4f} s "
             f"simulated in {s['wall_time_s']:.2f} s on {s['where']} (real-time factor {s['real_time_factor']:.3f}; "
             f"groups {s['group_wall_time_s']:.2f} s of core time, dt {s['dt_s']:g} s)",
             f"  {s['passage']['solver_duration_s']}"]
    if s["wheels"]:
        worst = max(s["wheels"], key=lambda w: w["peak_contact_force_n"])
        lines.append(f"  peak contact force     {worst['peak_contact_force_n'] / 1e3:9.2f} kN (wheel {worst['wheel']} at "
                     f"{worst['peak_contact_force_time_s']:.5f} s)")
    return lines
