"""benchmarks/run.py assembles BENCHMARKS.md from a saved results file (``--from-json``):
the script sections 7-11 carry their scripts' tables under their headings with the command,
the targets table takes its numbers from the scripts' JSON, a failed script shows its last
stderr lines, and a section that was not run says so. The saved file joins two real runs,
``run.py --sections 2 7 8 9 10 11 --quick --json`` and ``run.py --sections 1 3 4 5 --no-puma
--json`` (tests/data/bench_results_quick.json), and section 12 from ``run.py --sections 12
--json`` (the iiwa's URDF from ``$SERVOGEN_IIWA_URDF``), and section 14 from ``run.py
--sections 14 --quick --json``; no timing is asserted."""

from __future__ import annotations

import copy
import json
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
run = pytest.importorskip("run")  # benchmarks/run.py

SAVED = Path(__file__).parent / "data" / "bench_results_quick.json"


def report(tmp_path, saved) -> str:
    f = tmp_path / "results.json"
    f.write_text(json.dumps(saved))
    out = tmp_path / "BENCHMARKS.md"
    assert run.main(["--from-json", str(f), "--out", str(out)]) == 0
    return out.read_text()


def targets(md: str) -> dict[str, list[str]]:
    """Targets-table rows by issue column."""
    block = md.split("## Targets", 1)[1].split("\n## ", 1)[0]
    rows: dict[str, list[str]] = {}
    for line in block.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if line.startswith("| ") and len(cells) == 5 and cells[0] not in ("issue", "---"):
            rows.setdefault(cells[0], []).append(line)
    return rows


@pytest.fixture
def saved():
    return json.loads(SAVED.read_text())


def test_every_script_section_is_assembled_with_its_table_and_command(tmp_path, saved):
    md = report(tmp_path, saved)
    res = saved["results"]
    for n, (key, script, *_rest) in run.SCRIPTS.items():
        heading = f"## {n}. {run.SCRIPTS[n][5]}"
        assert heading in md, heading
        sec = md.split(heading, 1)[1].split("\n## ", 1)[0]
        assert f"`python benchmarks/{script}" in sec
        assert res[key]["returncode"] == 0
        table = [ln for ln in res[key]["markdown"].splitlines() if ln.startswith("|")]
        assert table and all(ln in sec for ln in table), key
    # a script's own top-level heading sits below the section's
    assert "\n# " not in md.split("## Targets", 1)[1]
    for heading in ("## 1. ", "## 2. ", "## 3. ", "## 4. ", "## 5. "):
        assert heading in md
    assert "## 6. " not in md
    assert "Sections not run in this report: 6 (codegen)." in md


def test_targets_take_the_scripts_numbers(tmp_path, saved):
    rows = targets(report(tmp_path, saved))
    res = saved["results"]
    s = res["sweep"]["data"]["simulate"]
    assert any(f"{s['process_x_real']:.0f}×" in r and "≥ 40× real time" in r for r in rows["11"])
    assert any(f"{s['loop_x_real']:.0f}×" in r and "≥ 400×" in r for r in rows["11"])
    assert any("overhead" in r and "ms" in r and "not run" not in r for r in rows["11"])
    e = res["c_controller"]["data"][0]["exported"]
    assert any(f"{e['controller_step_ns'][0]:.0f} ns" in r and "≤ 0.5 µs" in r for r in rows["13"])
    assert any(f"{e['plant_step_ns'][0]:.0f} ns" in r and "≤ 2 µs" in r for r in rows["13"])
    le = res["law_export"]["data"]["rows"][0]
    assert any(f"{le['controller_step_ns'][0]:.0f} ns" in r and "≤ 1 µs" in r
               and "puma560-slotine-li" in r for r in rows["23"])
    # the quick run skipped the rendered camera; the model-camera comparison is there
    assert sum("not run (`--skip-rendered`)" in r for r in rows["12"]) == 2
    assert any("≤ 0.05 px" in r and "px (largest" in r for r in rows["12"])
    # section 6 was not run, nor puma560 in section 5: their targets say so, with no verdict
    assert sum(r.endswith("| not run | — |") for r in rows["10"]) == 3
    assert any("puma560 derived" in r and r.endswith("| not run (`--no-puma`) | — |")
               for r in rows["10"])
    p6 = next(r for r in res["generation"]["rows"] if r["robot"] == "planar6")
    assert any("six-joint planar arm" in r and f"{p6['total']:.1f} s" in r for r in rows["10"])
    assert len(rows["1st round"]) == 4 and not any("not run" in r for r in rows["1st round"])


def test_a_failed_script_shows_its_stderr_and_a_missing_one_says_not_run(tmp_path, saved):
    broken = copy.deepcopy(saved)
    broken["results"]["mujoco"] = {**broken["results"]["mujoco"], "returncode": 1,
                                   "markdown": "", "stderr_tail": ["Traceback (most recent call last):",
                                                                   "RuntimeError: no OpenGL"]}
    broken["results"]["mujoco"].pop("data", None)
    del broken["results"]["c_controller"]
    md = report(tmp_path, broken)
    sec = md.split("## 9. ", 1)[1].split("\n## ", 1)[0]
    assert "**Failed** (exit code 1)" in sec and "RuntimeError: no OpenGL" in sec
    assert "## 8. " not in md and "8 (c_controller)" in md
    rows = targets(md)
    assert rows["12"] and all("failed" in r and r.endswith("| — |") for r in rows["12"])
    assert rows["13"] and all("| not run | — |" in r for r in rows["13"])
    assert "## 7. " in md and "## 11. " in md


def test_rendered_camera_targets_when_the_full_mujoco_script_ran(tmp_path, saved):
    full = copy.deepcopy(saved)
    cl = full["results"]["mujoco"]["data"]["closed_loop"]
    cl["MuJoCo plant + rendered camera 60 Hz"] = {
        **cl["servogen plant"], "tracking_max_px": [0.61, 2.4], "frames": 2401,
        "centroid_mean_px": 0.123, "centroid_max_px": 0.456}
    rows = targets(report(tmp_path, full))["12"]
    assert any("0.456 px (mean 0.123)" in r and r.endswith("| yes |") for r in rows)
    assert any("2.400 px" in r and r.endswith("| **no** |") for r in rows)
    assert not any("not run" in r for r in rows)


def test_a_script_that_fails_is_captured_not_raised(tmp_path, monkeypatch):
    spec = list(run.SCRIPTS[11])
    spec[1], spec[2] = "no_such_script.py", []
    monkeypatch.setitem(run.SCRIPTS, 11, tuple(spec))
    r = run.section_script(11, tmp_path)
    assert r["returncode"] != 0 and "data" not in r
    assert any("no_such_script.py" in ln for ln in r["stderr_tail"])
    md = "\n".join(run.section_script_markdown(11, r))
    assert "**Failed**" in md and "no_such_script.py" in md


def test_native_targets_take_every_function_and_arm(tmp_path, saved):
    """Issue 25: one target row per function, each arm's p10 ratio in it, met only when
    every arm is at most 0.3x Pinocchio's time."""
    rows = targets(report(tmp_path, saved))["25"]
    summary = saved["results"]["native_pinocchio"]["data"]["summary"]
    functions = sorted({r["function"] for r in summary})
    assert len(rows) == len(functions) == 8
    for fn in functions:
        arms = [r for r in summary if r["function"] == fn]
        row = next(x for x in rows if f"`{fn}` native" in x)
        assert all(f"{r['robot']} {r['ratio_p10']:.2f}×" in row for r in arms)
        assert row.endswith("| yes |") == all(r["ratio_p10"] <= 0.3 for r in arms)
    broken = copy.deepcopy(saved)
    del broken["results"]["native_pinocchio"]
    assert targets(report(tmp_path, broken))["25"] == [
        "| 25 | every function native vs Pinocchio (p10) | ≤ 0.3× | not run | — |"]
