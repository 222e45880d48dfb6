"""Rich tables shared by the commands that print per-robot metrics (`ik`, `metrics`)."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

# Columns of the printed table, in order: (key, label, format).
METRIC_COLUMNS = (
    ("keypoint_error_mm", "kp err mm", "{:.1f}"), ("root_speed_pcc", "root PCC", "{:.3f}"),
    ("activity_pcc", "activity PCC", "{:.3f}"), ("activity_pcc_smoothed_human", "activity ref", "{:.3f}"),
    ("limit_violations", "limit viol.", "{:d}"),
    ("foot_skate_mps", "skate m/s", "{:.3f}"), ("penetration_mm", "penetr. mm", "{:.1f}"),
    ("planted_roll_deg", "foot roll deg", "{:.1f}"),
    ("jerk_p95_radps3", "jerk p95", "{:.0f}"), ("self_collision_frames", "self-coll. fr", "{:d}"),
    ("robot_frames_per_s", "frames/s", "{:.0f}"),
)




def print_metrics(console: Console, table: dict[str, dict[str, float]], title: str,
                  summary: dict[str, float] | None = None) -> None:
    """One row per robot, plus an optional median row; a column no row has is left out, a
    metric one robot lacks shows ``-``."""
    columns = [c for c in METRIC_COLUMNS if any(c[0] in row for row in table.values())]
    grid = Table("robot", *(label for _, label, _ in columns), title=title, title_justify="left")
    rows = list(table.items()) + ([("median", summary)] if summary else [])
    for i, (name, row) in enumerate(rows):
        cells = []
        for key, _, fmt in columns:
            value = row.get(key)
            ok = value is not None and value == value  # NaN: not computable (e.g. a still clip)
            cells.append("-" if not ok else fmt.format(int(round(value)) if "d" in fmt else value))
        grid.add_row(name, *cells, end_section=summary is not None and i == len(rows) - 2)
    console.print(grid)


def result_console() -> Console:
    """stdout; pipes and CI logs get a width at which no column is cut."""
    out = Console()
    return out if out.is_terminal else Console(width=170)
