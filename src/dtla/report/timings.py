"""The stages' wall-clock (``reports/timings/*.json``, one file per stage run) as a Markdown table."""

from __future__ import annotations

import json
from pathlib import Path


def render_timings(timing_dir: Path) -> str:
    lines = ["# Stage wall-clock", "", "From `reports/timings/` (one JSON per stage run).", "",
             "| stage | seconds |", "|---|---:|"]
    total = 0.0
    for path in sorted(timing_dir.glob("*.json")):
        entry = json.loads(path.read_text())
        lines.append(f"| {entry['stage']} | {entry['seconds']:.1f} |")
        total += entry["seconds"]
    lines.append(f"| **total** | {total:.1f} |")
    return "\n".join(lines) + "\n"
