"""experiments/fig1.py: one picture of Fig. 1 and its table, from the shipped configs."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_fig1_writes_its_picture_table_and_figures(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("fig1", ROOT / "experiments" / "fig1.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--results", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "fig1.json").read_text())
    base, learned = doc["occupancy map"], doc["learned layer"]
    assert base["collisions"] > 0 and base["outcome"] == "gave_up"
    assert learned["outcome"] == "goal" and learned["collisions"] < base["collisions"]
    assert base["first_plan_length_m"] > 5.0  # start to goal is 6 m
    assert (tmp_path / "fig1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "python experiments/fig1.py" in (tmp_path / "fig1.md").read_text()
