"""The benchmark report, end to end at its smoke tier (runs too short for timings to mean anything,
so none are checked)."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

REPORT = Path(__file__).resolve().parent.parent / "benchmarks" / "report.py"


def test_smoke_report_writes_every_file_and_scene(tmp_path):
    out = tmp_path / "report"
    result = subprocess.run([sys.executable, str(REPORT), "--smoke", "--skip-rust", "--out", str(out)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr

    for name in ("report.md", "results.json", "rate_vs_n.png", "knob_contact_time.png",
                 "knob_crossover_velocity.png", "knob_root_tolerance.png", "knob_cell_width.png",
                 "knob_neighbour_skin.png"):
        assert (out / name).stat().st_size > 0, name
    for png in out.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    report = (out / "report.md").read_text()
    speed = report.split("Speed:", 1)[1].split("The error each ran at:", 1)[0]
    scenes = set(re.findall(r"^\| (B\d) \|", speed, flags=re.MULTILINE))
    assert scenes == {"B1", "B2", "B3", "B4", "B5"}
    for heading in ("## Targets", "## Rate against N", "## Memory", "## The Python layer", "## Replicas"):
        assert heading in report

    results = json.loads((out / "results.json").read_text())
    assert {r["scene"] for r in results["gases"]} == {"B1", "B2"}
    # the paired cost-growth ratio of each of the four gas series
    assert [(r["scene"], len(r["ratios"])) for r in results["growth"]] == [("B1", 2)] * 2 + [("B2", 2)] * 2
    assert all(r["low"] <= r["median"] <= r["high"] for r in results["growth"])
    assert all(r["first_side"] == ["small", "large"] for r in results["growth"])
    assert "Cost growth, paired" in report
    assert [r["scene"] for r in results["layers"]] == ["B3", "B4", "B5"]
    assert set(results["knobs"]) == {"contact_time", "crossover_velocity", "root_tolerance", "cell_width",
                                      "neighbour_skin"}
    # the cell-width sweep runs on cells, the skin sweep on lists where its skin is above 0
    assert all(r["neighbour_skin"] == 0 for r in results["knobs"]["cell_width"])
    assert all((r["neighbour_skin"] > 0) == (r["knob"] > 0) for r in results["knobs"]["neighbour_skin"])
    assert {m["kind"] for m in results["memory"]} == {"smooth", "smooth dense", "rough"}
    assert "### Neighbour-list skin (B1)" in report
    # one replica per usable core, timed both ways in each round
    replicas = results["replicas"]
    assert replicas["replicas"] >= 1
    if replicas["replicas"] > 1:
        assert len(replicas["sequential_seconds"]) == len(replicas["parallel_seconds"]) == 1
        # the machine's own scaling is measured in the same rounds
        assert len(replicas["process_alone_seconds"]) == len(replicas["process_together_seconds"]) == 1
        assert replicas["first_side"] == ["one after another"] and replicas["process_after_round"] == [1]
        assert replicas["speedup"] > 0 and replicas["speedup_fastest"] > 0 and replicas["process_speedup"] > 0
    # both sides of the Python layer's pairs run on one CPU this process may use
    if hasattr(os, "sched_setaffinity"):
        assert results["overhead"]["cpu"] in os.sched_getaffinity(0)
    assert results["machine"]["commit"]
    # every measurement printed its line as it finished
    assert result.stdout.count("events/s") >= len(results["gases"]) + 3
