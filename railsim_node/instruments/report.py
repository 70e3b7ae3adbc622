"""Text lines of the detector figures for `railsim simulate`'s printed summary."""

from __future__ import annotations

MAX_WHEEL_LINES = 16


def detector_lines(inst: dict) -> list[str]:
    wheels = inst["wheels"]
    lines = [f"  wheel detector ({len(wheels)} wheels, alarms at "
             f"{', '.join(f'{lv / 1e3:.0f}' for lv in inst['alarm_levels_n'])} kN):"]
    for w in wheels[:MAX_WHEEL_LINES]:
        if w["bridges_measured"] == 0:
            lines.append(f"    wheel {w['wheel']:3d}: not measured (has not reached the instrumented cribs)")
            continue
        alarm = f"  ALARM >= {w['alarm_level_n'] / 1e3:.0f} kN" if w["alarm_index"] else ""
        lines.append(f"    wheel {w['wheel']:3d}: peak {w['peak_load_n'] / 1e3:8.2f} kN at {w['peak_time_s']:.5f} s "
                     f"({w['peak_bridge']}), mean {w['mean_load_n'] / 1e3:7.2f} kN, dynamic ratio "
                     f"{w['dynamic_ratio']:5.2f}{alarm}{'' if w['complete'] else '  (still on the site)'}")
    if len(wheels) > MAX_WHEEL_LINES:
        lines.append(f"    ... {len(wheels) - MAX_WHEEL_LINES} more wheels in the JSON summary")
    return lines
