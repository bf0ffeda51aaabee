"""hexbug bench: the Pareto front, a failing or missing benchmark never hides the others, the quick
report (CI smoke test: every section, finite headline numbers that agree with the CSV files)."""

import html
import json
import math
import re
import textwrap

import numpy as np
import pandas as pd
import pytest

from modelfit.bench.machine import footer, machine_info
from modelfit.bench.report import pareto_front
from modelfit.bench.run import BENCHMARKS, Benchmark, run_bench, run_benchmark
from modelfit.cli import main as hexbug


def test_pareto_front_known_answer():
    cost = [1.0, 2.0, 2.0, 3.0, 4.0, 0.5, np.nan, 5.0]
    error = [5.0, 3.0, 4.0, 3.5, 1.0, 6.0, 0.1, 1.0]
    # 0.5/6 -> 1/5 -> 2/3 -> 4/1; (2,4) and (3,3.5) are beaten by (2,3); (5,1) ties (4,1) at a higher cost
    assert pareto_front(cost, error).tolist() == [5, 0, 1, 4]
    assert pareto_front([], []).tolist() == []


def test_machine_info_and_footer_name_the_machine():
    info = machine_info()
    assert info["cores"] >= 1 and info["cpu"]
    text = footer(info, {"mean": 3.25, "max": 4.0})
    for key in ("cpu", "python", "numpy", "numba", "opencv", "date"):
        assert str(info[key]) in text
    assert "load avg 3.2" in text or "load avg 3.3" in text


def _script(path, body):
    path.write_text(textwrap.dedent(body))


def test_failing_missing_and_slow_benchmarks_are_reported_and_do_not_hide_the_others(tmp_path):
    scripts = tmp_path / "scripts"
    scripts.mkdir()
    _script(scripts / "boom.py", """
        def main(quick, outdir):
            raise ValueError("boom: no such knob")
    """)
    _script(scripts / "nomain.py", "x = 1\n")
    _script(scripts / "slow.py", """
        import time
        def main(quick, outdir):
            time.sleep(60)
    """)
    _script(scripts / "sweepish.py", """
        import pandas as pd
        from pathlib import Path
        def main(quick, outdir):
            pd.DataFrame({"mode": ["serial", "local-1", "local-2"], "workers": [1, 1, 2], "n_tasks": [6, 6, 6],
                          "wall_s": [3.0, 4.0, 2.0], "tasks_per_s": [2.0, 1.5, 3.0], "cluster_start_s": [0, 1, 1],
                          "warmup_s": [1, 1, 1], "task_cpu_s": [0.5, 0.5, 0.5], "task_wall_s": [0.5, 0.5, 0.6],
                          "node_steps_per_task": [100, 100, 100], "load_avg_1min": [1, 1, 1],
                          "ratio_to_serial": [1.0, 0.75, 1.5]}).to_csv(Path(outdir) / "sweep_speed.csv", index=False)
    """)
    benches = (Benchmark("simulate", "boom.py", "Simulator"), Benchmark("track", "nomain.py", "Tracker"),
               Benchmark("scenes", "slow.py", "Scenes"), Benchmark("fit", "absent.py", "Fit"),
               Benchmark("sweep", "sweepish.py", "Sweeps"))
    out = tmp_path / "out"
    slow = run_benchmark(benches[2], quick=True, outdir=tmp_path / "slow", scripts_dir=scripts, timeout=1.5)
    assert slow["status"] == "failed" and "time-out of 1.5 s" in slow["note"] and slow["seconds"] < 30
    report = run_bench(out, quick=True, scripts_dir=scripts, timeout=120, benchmarks=benches, echo=None,
                       only=["simulate", "track", "fit", "sweep"])
    summary = json.loads((out / "report" / "summary.json").read_text())
    runs = {r["benchmark"]: r for r in summary["runs"]}
    assert runs["simulate"]["status"] == "failed" and "ValueError: boom: no such knob" in runs["simulate"]["note"]
    assert runs["track"]["status"] == "failed" and "defines no main" in runs["track"]["note"]
    assert runs["scenes"]["status"] == "not run" and "--only" in runs["scenes"]["note"]
    assert runs["fit"]["status"] == "missing" and "absent.py does not exist" in runs["fit"]["note"]
    assert runs["sweep"]["status"] == "ok"
    assert summary["headline"]["sweeps local-2: tasks per second"] == 3.0
    assert summary["headline"]["sweeps local-2: ratio to serial"] == 1.5
    text = report.read_text()
    for title in ("Simulator", "Tracker", "Scenes", "Fit", "Sweeps"):
        assert f"## {title}" in text
    assert "boom: no such knob" in text and "absent.py does not exist" in text
    # running one benchmark again keeps the others' results of the earlier run
    run_bench(out, quick=True, scripts_dir=scripts, timeout=120, benchmarks=benches, echo=None, only=["sweep"])
    again = {r["benchmark"]: r for r in json.loads((out / "report" / "summary.json").read_text())["runs"]}
    assert again["simulate"]["status"] == "failed" and "kept from an earlier run" in again["simulate"]["note"]
    assert again["scenes"]["status"] == "not run" and again["sweep"]["status"] == "ok"
    assert (out / "report" / "sweep_speed.png").stat().st_size > 1000


def test_full_only_benchmarks_run_with_full_at_their_full_size(tmp_path):
    scripts = tmp_path / "scripts"
    scripts.mkdir()
    _script(scripts / "sizes.py", """
        from pathlib import Path
        def main(quick, outdir, full=False):
            Path(outdir, "size.txt").write_text("quick" if quick else "full" if full else "default")
    """)
    benches = (Benchmark("hours", "sizes.py", "Hours", full_only=True),)
    out = tmp_path / "out"
    run_bench(out, scripts_dir=scripts, benchmarks=benches, echo=None)
    run = json.loads((out / "report" / "runs.json").read_text())["runs"][0]
    assert run["status"] == "not run" and "--full" in run["note"]
    run_bench(out, scripts_dir=scripts, benchmarks=benches, echo=None, full=True)
    assert (out / "report" / "hours" / "size.txt").read_text() == "full"
    run_bench(out, scripts_dir=scripts, benchmarks=benches, echo=None, only=["hours"])
    assert (out / "report" / "hours" / "size.txt").read_text() == "default"


@pytest.mark.parametrize("argv, message", [
    (["--only", "simulator"], "unknown benchmark 'simulator'"),
    (["--timeout", "0"], "--timeout must be > 0"),
    (["--quick", "--full"], "--quick and --full exclude each other"),
])
def test_bad_options(tmp_path, capsys, argv, message):
    assert hexbug(["bench", "-o", str(tmp_path), *argv]) == 2
    assert message in capsys.readouterr().err


def test_output_that_is_a_file(tmp_path, capsys):
    f = tmp_path / "report.md"
    f.write_text("x")
    assert hexbug(["bench", "--only", "sweep", "-o", str(f)]) == 2
    assert "is a file" in capsys.readouterr().err


_NUMBER = re.compile(r"^-?\d+(\.\d+)?(e[+-]?\d+)?$")


def test_quick_bench_report(tmp_path):
    """The CI smoke test: hexbug bench --quick writes every section with finite numbers."""
    out = tmp_path / "bench"
    assert hexbug(["bench", "--quick", "-o", str(out)]) == 0
    check_report(out)


def check_report(out):
    """Every section, finite headline numbers that agree with the raw CSV tables, every linked PNG."""
    text = (out / "REPORT.md").read_text()
    summary = json.loads((out / "report" / "summary.json").read_text())
    for heading in ["Summary", "Benchmarks run"] + [b.title for b in BENCHMARKS]:
        assert f"\n## {heading}\n" in text
    runs = {r["benchmark"]: r for r in summary["runs"]}
    from modelfit.bench.run import benchmarks_dir

    for b in BENCHMARKS:  # every benchmark whose script exists ran to the end (the hours-long ones: --full only)
        exists = (benchmarks_dir() / b.script).is_file()
        expected = "not run" if b.full_only else "ok" if exists else "missing"
        assert runs[b.name]["status"] == expected, runs[b.name]
    head = summary["headline"]
    assert head and all(v is not None and math.isfinite(v) for v in head.values()), head
    # the summary table of the report shows the same finite numbers
    rows = re.findall(r"^\| ([^|]+) \| ([^|]+) \|$", text.split("## Summary")[1].split("## Benchmarks run")[0], re.M)
    shown = {html.unescape(k.strip()): v.strip() for k, v in rows[1:]}
    assert set(shown) == set(head) and all(_NUMBER.match(v) for v in shown.values()), shown
    # headline numbers agree with the raw tables of the same run
    rep = out / "report"
    if runs["sweep"]["status"] == "ok":
        sw = pd.read_csv(rep / "sweep" / "sweep_speed.csv").set_index("mode")
        assert np.allclose(sw.tasks_per_s, sw.n_tasks / sw.wall_s, rtol=1e-3)
        assert head["sweeps local-2: ratio to serial"] == pytest.approx(
            sw.loc["local-2", "tasks_per_s"] / sw.loc["serial", "tasks_per_s"], rel=1e-3)
    if runs["track"]["status"] == "ok":
        tr = pd.read_csv(rep / "track" / "track_speed.csv").set_index("pipeline")
        assert head["tracker pipeline (decoding included): steady fps / decode-only fps"] == pytest.approx(
            tr.loc["hexbug", "fps_steady"] / tr.loc["decode", "fps"], rel=1e-6)
        assert head["tracker pipeline (decoding and first-frame search included): fps / decode-only fps"] == (
            pytest.approx(tr.loc["hexbug", "fps"] / tr.loc["decode", "fps"], rel=1e-6))
    if runs["simulate"]["status"] == "ok":
        sp = pd.read_csv(rep / "simulate" / "simulate_speed.csv")
        one = sp[(sp.case == "W2xL12 single") & (sp.integrator == "euler")].iloc[0]
        assert one.speedup == pytest.approx(one.numpy_ns_per_node_step / one.numba_ns_per_node_step, rel=1e-6)
        assert head["simulator W2xL12 Euler: speed ratio to dense numpy (same run)"] == pytest.approx(one.speedup)
    # every figure the report links exists and is a PNG
    for link in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
        assert (out / link).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", link
    assert summary["main_figure"] == "summary.png"
