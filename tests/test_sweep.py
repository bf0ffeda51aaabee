"""Sweeps on Dask: file schema, grid, seeds, determinism serial == local cluster, resume, retries."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hexbug_tracking.errors import ParameterError
from hexbug_tracking.lattice import Ladder, ladder_mode_closed_form, normal_modes
from modelfit.cli import main as hexbug
from modelfit.sweeps import sweep as sw
from modelfit.sweeps.batch import open_client, read_results
from modelfit.sweeps.registry import ModelSpec, register_model
from modelfit.sweeps.videos import track_batch

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "sweeps" / "smoke.toml"
#: columns that depend on where and how fast a task ran, not on what it computed
COST_COLUMNS = ["wall_s", "cpu_s", "host"]


@pytest.fixture(scope="module")
def client():
    """One 2-worker local cluster for the whole module (a cluster start costs seconds)."""
    c = open_client(workers=2)
    yield c
    cluster = c.cluster
    c.close()
    cluster.close()


def test_local_workers_keep_glibc_dynamic_mmap_threshold(client):
    """The nanny's default MALLOC_TRIM_THRESHOLD_ (fixed 64 KiB) is not set in the workers: a fixed value
    turns off glibc's dynamic mmap threshold and cost the sweep tasks 8-10 % more CPU (bench_sweep.py)."""
    import os

    env = client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_"))
    assert len(env) == 2 and set(env.values()) == {None}
    assert set(client.run(lambda: os.environ.get("OPENBLAS_NUM_THREADS")).values()) == {"1"}  # kept


def _observables(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=COST_COLUMNS).reset_index(drop=True)


# ----------------------------------------------------------------------------- tiny test models
CALLS: list = []


def counting_task(point, *, seed, run, output):
    """A small numpy simulation: an Ornstein-Uhlenbeck walk x' = -x + sqrt(2 D) xi from the task seed."""
    CALLS.append(point["Pi"])
    rng = np.random.default_rng(seed)
    n = int(round(run["duration"] / run["dt"]))
    x = np.zeros(n)
    kicks = rng.standard_normal(n) * np.sqrt(2 * point["D"] * run["dt"])
    for i in range(1, n):
        x[i] = x[i - 1] * (1 - run["dt"]) + kicks[i]
    return {"observables": {"var": float(np.var(x)), "pi_echo": point["Pi"]},
            "curves": {"walk": {"i": np.arange(0, n, 100), "x": x[::100]}}}


class Interrupt(BaseException):
    """Stands for a kill (SIGINT / SIGKILL) in the middle of a sweep: not an ordinary task error."""


KILL = {"at": None}


def interrupting_task(point, *, seed, run, output):
    if point["Pi"] == KILL["at"]:
        raise Interrupt("killed")
    return counting_task(point, seed=seed, run=run, output=output)


FAILURES = {"remaining": 0}


def failing_task(point, *, seed, run, output):
    if point["Pi"] == 2.0 and FAILURES["remaining"] != 0:
        FAILURES["remaining"] -= 1
        raise ValueError(f"solver diverged at Pi={point['Pi']}")
    return counting_task(point, seed=seed, run=run, output=output)


def always_failing_task(point, *, seed, run, output):
    if point["Pi"] == 2.0:
        raise ValueError("solver diverged")
    return {"observables": {"pi_echo": point["Pi"]}, "curves": {}}


def _resolve_plain(point):
    return {"Pi": float(point["Pi"]), "D": float(point["D"])}


for _name, _func in [("test_counting", counting_task), ("test_interrupting", interrupting_task),
                     ("test_failing", failing_task), ("test_always_failing", always_failing_task)]:
    register_model(ModelSpec(_name, _func, resolve=_resolve_plain))


def _toy(model="test_counting", pis=(1.0, 2.0, 3.0, 4.0), replicas=1, retries=1, seed=5):
    return sw.parse_sweep({"sweep": {"model": model, "seed": seed, "replicas": replicas, "retries": retries},
                           "grid": {"Pi": list(pis), "D": [0.5]}, "run": {"dt": 0.01, "duration": 20.0,
                                                                         "save_every": 1}})


# ----------------------------------------------------------------------------- determinism
def test_smoke_local_cluster_equals_serial(client, tmp_path):
    serial = sw.run_sweep(SMOKE, tmp_path / "serial", serial=True)
    dist = sw.run_sweep(SMOKE, tmp_path / "dask", client=client)
    sweep = sw.load_sweep(SMOKE)
    assert serial.n_tasks == dist.n_tasks == sweep.n_tasks == 6
    assert (serial.table["status"] == "ok").all() and (dist.table["status"] == "ok").all()
    pd.testing.assert_frame_equal(_observables(serial.table), _observables(dist.table), check_exact=True)
    assert set(serial.curves) == set(dist.curves) == {"spectrum", "modes"}
    for name in serial.curves:
        pd.testing.assert_frame_equal(serial.curves[name], dist.curves[name], check_exact=True)
    # the merged files hold the same as the returned tables
    table, curves = read_results(tmp_path / "dask")
    pd.testing.assert_frame_equal(_observables(table), _observables(dist.table), check_exact=True)
    # replicas differ (their own seeds), grid points are in file order
    assert table["seed"].nunique() == len(table)
    assert list(table["Pi_over_omega2"]) == [0.9, 0.9, 2.5, 2.5, 4.17, 4.17]


def test_smoke_cli_one_worker_equals_serial(tmp_path, capsys):
    serial = sw.run_sweep(SMOKE, tmp_path / "serial", serial=True)
    assert hexbug(["sweep", str(SMOKE), "-o", str(tmp_path / "one"), "--workers", "1", "--no-progress"]) == 0
    assert "6 tasks: 0 already finished, 6 run now, 0 failed" in capsys.readouterr().out
    table, curves = read_results(tmp_path / "one")
    pd.testing.assert_frame_equal(_observables(serial.table), _observables(table), check_exact=True)
    pd.testing.assert_frame_equal(serial.curves["spectrum"], curves["spectrum"], check_exact=True)


def test_smoke_physics_free_rotational_diffusion(tmp_path):
    """The reduction against a closed form: at Pi = 0 the polarity diffuses freely, so theta is
    uniform (density 1/(2 pi)) and <m^2> = <cos^2> = 1/2."""
    sweep = sw.parse_sweep({"sweep": {"model": "rail", "seed": 3}, "grid": {"Pi": 0.0, "D": 1.0},
                            "run": {"dt": 0.01, "duration": 4000.0, "save_every": 10},
                            "output": {"density": True, "density_bins": 12}})
    result = sw.run_sweep(sweep, tmp_path, serial=True)
    row = result.table.iloc[0]
    # <m^2> is a mean over ~T / tau = 4000 / 0.5 independent samples of cos^2 (variance 1/8):
    # standard error of <m^2> ~ 0.008, of its square root ~ 0.006; 5 sigma
    assert row["rms_m"] == pytest.approx(np.sqrt(0.5), abs=0.03)
    density = result.curves["density"]["density"].to_numpy()
    # a bin holds p = 1/12 of the time; theta decorrelates over ~1/D = 1 (slowest circular mode),
    # so ~T / 2 = 2000 independent looks: relative error sqrt((1 - p) / (p 2000)) ~ 0.07; 4 sigma
    assert np.allclose(density, 1 / (2 * np.pi), rtol=0.3)
    assert density.sum() * 2 * np.pi / 12 == pytest.approx(1.0, rel=1e-12)


def test_ladder_reduction_at_zero_coupling(tmp_path):
    """At Pi = 0 the N polarities diffuse independently: <M_perp^2> = 1/(2N) and every mode gets
    the equipartition value <a_k^2> = 1/(2N); sum_k a_k^2 = 1 in every frame (Parseval)."""
    sweep = sw.parse_sweep({"sweep": {"model": "ladder", "seed": 11}, "grid": {"Pi": 0.0, "D": 0.1},
                            "run": {"dt": 0.05, "duration": 5000.0, "save_every": 10},
                            "output": {"modes": True}})
    result = sw.run_sweep(sweep, tmp_path, serial=True)
    row = result.table.iloc[0]
    n = 24
    # M_perp decorrelates over 1/D = 10: ~ T / (2 tau) = 250 independent values, relative error of
    # <M_perp^2> ~ sqrt(2 / 250) = 0.09, of its square root ~ 0.045: 4.5 sigma
    assert row["rms_M_perp"] == pytest.approx(1 / np.sqrt(2 * n), rel=0.2)
    assert row["rms_M_par"] == pytest.approx(1 / np.sqrt(2 * n), rel=0.2)
    modes = result.curves["modes"]
    assert len(modes) == 2 * n and modes["polarity_ms"].sum() == pytest.approx(1.0, rel=1e-12)
    assert row["a1_ms"] == modes["polarity_ms"].iloc[0]
    assert modes["polarity_ms"].mean() == pytest.approx(1 / (2 * n), rel=1e-12)
    assert row["regime"] == "disordered"


# ----------------------------------------------------------------------------- seeds and grid
def test_seeds_do_not_depend_on_the_rest_of_the_grid():
    small = {t.params["Pi"]: (t.seed, t.task_id) for t in sw.expand_tasks(_toy(pis=(2.0, 3.0)))}
    large = {t.params["Pi"]: (t.seed, t.task_id) for t in sw.expand_tasks(_toy(pis=(4.0, 3.0, 1.0, 2.0)))}
    assert small[2.0] == large[2.0] and small[3.0] == large[3.0]
    replicas = sw.expand_tasks(_toy(pis=(2.0,), replicas=3))
    assert len({t.seed for t in replicas}) == 3
    assert replicas[0].seed == small[2.0][0]
    assert sw.expand_tasks(_toy(pis=(2.0,), seed=6))[0].seed != small[2.0][0]
    assert all(0 <= t.seed < 2 ** 63 for t in replicas)


def test_expand_range():
    assert sw.expand_range({"start": 1, "stop": 3, "num": 5}) == [1.0, 1.5, 2.0, 2.5, 3.0]
    assert sw.expand_range({"start": 1e-5, "stop": 1e-1, "num": 5, "spacing": "log"}) == pytest.approx(
        [1e-5, 1e-4, 1e-3, 1e-2, 1e-1], rel=1e-12)
    assert sw.expand_range({"start": 0.5, "stop": 1.0, "step": 0.25}) == [0.5, 0.75, 1.0]
    assert sw.expand_range({"start": 0.5, "stop": 0.9, "step": 0.25}) == [0.5, 0.75]


def test_size_series_keeps_aspect_ratio_and_lowest_mode_energy():
    sweep = sw.parse_sweep({"sweep": {"model": "ladder", "seed": 1},
                            "structure": {"width": 2, "length": 12, "prestretch": 1.28},
                            "grid": {"Pi_over_omega2": 4.17, "D": 1e-3, "N": [6, 24, 54, 96, 150]}})
    points = [t.params for t in sw.expand_tasks(sweep)]
    assert [(p["width"], p["length"]) for p in points] == [(1, 6), (2, 12), (3, 18), (4, 24), (5, 30)]
    omega2_ref = ladder_mode_closed_form(2, 12, 1.28)[0][0]
    assert omega2_ref == pytest.approx(0.012713, abs=1e-6)
    for p in points:
        network = Ladder(p["width"], p["length"], 1.28, stiffness=p["stiffness"], rung_stiffness=p["stiffness"])
        assert normal_modes(network, k=1).omega2[0] == pytest.approx(omega2_ref, rel=1e-10)
        assert p["omega2"] == pytest.approx(omega2_ref, rel=1e-10)
        assert p["Pi"] == pytest.approx(4.17 * omega2_ref, rel=1e-12)
        assert p["Pi_c"] == pytest.approx(2 * (omega2_ref + 1e-3), rel=1e-12)
    # closed form of the rescaling: omega_1^2 ~ sin^2(pi / (2 (L + 1)))
    assert points[4]["stiffness"] == pytest.approx(np.sin(np.pi / 26) ** 2 / np.sin(np.pi / 62) ** 2, rel=1e-10)


# ----------------------------------------------------------------------------- resume, retries
def test_rerun_skips_finished_tasks(tmp_path):
    CALLS.clear()
    first = sw.run_sweep(_toy(), tmp_path, serial=True)
    assert (first.n_tasks, first.n_skipped, first.n_run) == (4, 0, 4) and len(CALLS) == 4
    CALLS.clear()
    again = sw.run_sweep(_toy(), tmp_path, serial=True)
    assert (again.n_skipped, again.n_run, len(CALLS)) == (4, 0, 0)
    pd.testing.assert_frame_equal(first.table, again.table)
    # a larger grid in the same folder runs only the new points
    CALLS.clear()
    grown = sw.run_sweep(_toy(pis=(1.0, 2.0, 3.0, 4.0, 5.0, 6.0)), tmp_path, serial=True)
    assert (grown.n_skipped, grown.n_run, sorted(CALLS)) == (4, 2, [5.0, 6.0])
    assert len(grown.table) == 6 and len(grown.curves["walk"]) == 6 * 20


def test_interrupted_sweep_resumes_without_losing_finished_tasks(tmp_path):
    sweep = _toy(model="test_interrupting")
    CALLS.clear()
    KILL["at"] = 3.0
    try:
        with pytest.raises(Interrupt):
            sw.run_sweep(sweep, tmp_path, serial=True)
    finally:
        KILL["at"] = None
    finished = sorted(p.name for p in (tmp_path / "tasks").glob("*.parquet") if p.name.count(".") == 1)
    assert len(finished) == 2 and CALLS == [1.0, 2.0]  # the two tasks before the kill are on disk
    assert not list((tmp_path / "tasks").glob(".*.tmp"))  # nothing half-written
    CALLS.clear()
    resumed = sw.run_sweep(sweep, tmp_path, serial=True)
    assert (resumed.n_skipped, resumed.n_run, CALLS) == (2, 2, [3.0, 4.0])
    clean = sw.run_sweep(sweep, tmp_path / "clean", serial=True)
    pd.testing.assert_frame_equal(_observables(resumed.table), _observables(clean.table), check_exact=True)
    pd.testing.assert_frame_equal(resumed.curves["walk"], clean.curves["walk"], check_exact=True)


def test_failing_task_is_retried_then_reported(tmp_path):
    FAILURES["remaining"] = 1  # fails once, succeeds on the retry
    CALLS.clear()
    ok = sw.run_sweep(_toy(model="test_failing", retries=1), tmp_path / "once", serial=True)
    assert ok.n_failed == 0 and ok.table.loc[ok.table["Pi"] == 2.0, "attempts"].item() == 2

    FAILURES["remaining"] = -1  # fails for ever
    bad = sw.run_sweep(_toy(model="test_failing", retries=2), tmp_path / "always", serial=True)
    assert bad.n_failed == 1 and len(bad.table) == 4  # reported, not dropped
    row = bad.table[bad.table["Pi"] == 2.0].iloc[0]
    assert (row["status"], row["attempts"]) == ("failed", 3)
    assert row["error"] == "ValueError: solver diverged at Pi=2.0" and np.isnan(row["var"])
    assert (bad.table.loc[bad.table["Pi"] != 2.0, "status"] == "ok").all()
    # a rerun retries only the failed task; once it succeeds the failure record is gone
    FAILURES["remaining"] = 0
    CALLS.clear()
    fixed = sw.run_sweep(_toy(model="test_failing", retries=2), tmp_path / "always", serial=True)
    assert (fixed.n_skipped, fixed.n_run, fixed.n_failed, CALLS) == (3, 1, 0, [2.0])
    assert not list((tmp_path / "always" / "tasks").glob("*.failed.parquet"))


def test_failing_task_on_the_cluster_is_reported(client, tmp_path, capsys):
    result = sw.run_sweep(_toy(model="test_always_failing", retries=1), tmp_path, client=client)
    assert result.n_failed == 1 and len(result.table) == 4
    row = result.table[result.table["Pi"] == 2.0].iloc[0]
    assert (row["status"], row["attempts"], row["error"]) == ("failed", 2, "ValueError: solver diverged")
    assert list(result.table.loc[result.table["status"] == "ok", "pi_echo"]) == [1.0, 3.0, 4.0]


def test_batches_of_tasks_give_the_same_results_and_keep_failures_apart(client, tmp_path):
    """Several tasks per submission (sizes 3, 3, 2 here): same rows as one task per submission; a task
    failing inside a batch is reported alone, its batch-mates finish."""
    from modelfit.sweeps.batch import _batches

    sweep = _toy(pis=(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0))
    tasks = sw.expand_tasks(sweep)
    assert [len(b) for b in _batches(tasks, 3, 2)] == [3, 3, 2]
    assert [len(b) for b in _batches(tasks * 3, None, 2)] == [3] * 8  # default: about four batches per worker
    batched = sw.run_sweep(sweep, tmp_path / "batched", client=client, batch_size=3)
    single = sw.run_sweep(sweep, tmp_path / "single", client=client, batch_size=1)
    pd.testing.assert_frame_equal(_observables(batched.table), _observables(single.table), check_exact=True)
    failing = sw.run_sweep(_toy(model="test_always_failing"), tmp_path / "failing", client=client, batch_size=2)
    assert failing.n_failed == 1 and list(failing.table["status"]) == ["ok", "failed", "ok", "ok"]
    with pytest.raises(ParameterError, match="batch_size must be >= 1"):
        sw.run_sweep(sweep, tmp_path / "bad", client=client, batch_size=0)


def test_cli_reports_failures_with_exit_status_1(tmp_path, capsys):
    path = tmp_path / "fail.toml"
    path.write_text('[sweep]\nmodel = "test_always_failing"\nseed = 1\n[grid]\nPi = [1.0, 2.0]\nD = 0.5\n'
                    '[run]\nduration = 1.0\nsave_every = 1\n')
    assert hexbug(["sweep", str(path), "-o", str(tmp_path / "out"), "--serial"]) == 1
    out = capsys.readouterr().out
    assert "2 tasks: 0 already finished, 2 run now, 1 failed" in out
    assert "after 2 attempts: ValueError: solver diverged" in out


# ----------------------------------------------------------------------------- bad sweep files
GOOD = {"sweep": {"model": "rail", "seed": 1}, "grid": {"Pi": [1.0], "D": [0.1]},
        "run": {"dt": 0.01, "duration": 10.0}}


def _with(section, key, value):
    data = {k: dict(v) for k, v in GOOD.items()}
    data.setdefault(section, {})
    if value is _DELETE:
        del data[section][key]
    else:
        data[section][key] = value
    return data


_DELETE = object()

BAD_FILES = {
    "unknown_section": ({**GOOD, "physics": {"a": 1}}, r"physics: unknown section"),
    "unknown_run_key": (_with("run", "dtt", 0.1), r"run\.dtt: unknown key"),
    "missing_model": (_with("sweep", "model", _DELETE), r"sweep\.model: missing"),
    "unknown_model": (_with("sweep", "model", "laddr"), r"sweep\.model: unknown model 'laddr'"),
    "missing_seed": (_with("sweep", "seed", _DELETE), r"sweep\.seed: missing"),
    "negative_seed": (_with("sweep", "seed", -1), r"sweep\.seed: must be >= 0"),
    "zero_replicas": (_with("sweep", "replicas", 0), r"sweep\.replicas: must be >= 1"),
    "fractional_replicas": (_with("sweep", "replicas", 1.5), r"sweep\.replicas: expected an integer"),
    "negative_noise": (_with("grid", "D", [0.1, -0.1]), r"grid\.D: must be >= 0"),
    "negative_pi": (_with("grid", "Pi", -1.0), r"grid\.Pi: must be >= 0"),
    "string_pi": (_with("grid", "Pi", ["big"]), r"grid\.Pi: expected a number"),
    "boolean_noise": (_with("grid", "D", True), r"grid\.D: expected a number"),
    "empty_list": (_with("grid", "D", []), r"grid\.D: an empty list"),
    "repeated_values": (_with("grid", "Pi", [1.0, 1.0]), r"grid\.Pi: repeated values"),
    "two_pi_keys": (_with("grid", "Pi_over_omega2", [2.0]), r"grid\.Pi: give exactly one of"),
    "no_pi": (_with("grid", "Pi", _DELETE), r"grid\.Pi: give exactly one of"),
    "no_noise": (_with("grid", "D", _DELETE), r"grid\.D: missing"),
    "size_series_on_rail": (_with("grid", "N", [24]), r"grid\.N: unknown key for model 'rail'"),
    "range_without_num": (_with("grid", "Pi", {"start": 1, "stop": 2}), r"grid\.Pi: a range needs exactly one"),
    "range_unknown_key": (_with("grid", "Pi", {"start": 1, "stop": 2, "nun": 3}), r"grid\.Pi\.nun: unknown range"),
    "log_range_from_zero": (_with("grid", "D", {"start": 0, "stop": 1, "num": 3, "spacing": "log"}),
                            r"grid\.D: a log range needs start > 0"),
    "zero_dt": (_with("run", "dt", 0.0), r"run\.dt: must be > 0"),
    "infinite_duration": (_with("run", "duration", float("inf")), r"run\.duration: expected a finite"),
    "duration_below_dt": (_with("run", "duration", 0.001), r"run\.duration: .* shorter than two saved samples"),
    "unknown_integrator": (_with("run", "integrator", "rk4"), r"run\.integrator: must be 'euler' or 'heun'"),
    "segment_longer_than_run": (_with("output", "segment", 100.0), r"output\.segment: .* longer than the run"),
    "output_not_boolean": (_with("output", "spectrum", "yes"), r"output\.spectrum: expected true or false"),
    "structure_unknown_key": (_with("structure", "width", 2), r"structure\.width: unknown key for model 'rail'"),
    "structure_zero_stiffness": (_with("structure", "omega2", 0.0), r"structure\.omega2: must be > 0"),
    "rail_distance_to_threshold": ({**_with("grid", "Pi", _DELETE), "grid": {"Pi_minus_Pic": [0.1], "D": [0.1]}},
                                   r"grid point .*Pi_minus_Pic is the coarse-grained distance"),
    "section_not_table": ({**GOOD, "run": 3}, r"run: must be a table"),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_sweep_file_gives_specific_error(case):
    data, message = BAD_FILES[case]
    with pytest.raises(ParameterError, match=message):
        sw.parse_sweep(data, source="bad.toml")


@pytest.mark.parametrize("case, grid, message", [
    ("size_not_on_the_series", {"Pi": 0.05, "D": 1e-3, "N": [25]}, r"N = 25 is not a 2 x 12 ladder scaled"),
    ("unstretched_ladder", {"Pi": 0.05, "D": 1e-3}, r"prestretch must be > 1"),
])
def test_bad_ladder_grid(case, grid, message):
    structure = {"prestretch": 1.0} if case == "unstretched_ladder" else {}
    with pytest.raises(ParameterError, match=message):
        sw.parse_sweep({"sweep": {"model": "ladder", "seed": 1}, "structure": structure, "grid": grid})


def test_coarse_mode_needs_noise():
    with pytest.raises(ParameterError, match=r"coarse-grained mode needs D > 0"):
        sw.parse_sweep({"sweep": {"model": "cg_mode", "seed": 1}, "grid": {"Pi_minus_Pic": 0.1, "D": [0.0, 0.1]}})


def test_unreadable_sweep_files(tmp_path):
    with pytest.raises(ParameterError, match=r"cannot read the sweep file"):
        sw.load_sweep(tmp_path / "missing.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[sweep\nmodel = 'rail'\n")
    with pytest.raises(ParameterError, match=r"broken\.toml: not valid TOML"):
        sw.load_sweep(broken)
    assert hexbug(["sweep", str(broken), "-o", str(tmp_path / "o")]) == 2


def test_bundled_sweep_files_are_valid():
    paths = sorted((ROOT / "sweeps").glob("*.toml"))
    assert SMOKE in paths
    for path in paths:
        sweep = sw.load_sweep(path)
        assert sweep.n_tasks >= 1
        assert tomllib.loads(path.read_text())["sweep"]["seed"] == sweep.seed


# ----------------------------------------------------------------------------- batches of videos
def test_track_batch_equals_direct_tracking_and_reports_a_bad_video(tmp_path, capsys):
    from _scenes import ladder_video, write_folder

    from hexbug_tracking.io.tracks import read_tracks
    from hexbug_tracking.track import track_video

    videos = []
    for seed in (1, 2):
        frames, _, _, _ = ladder_video(width=2, length=4, resolution=(640, 360), n_frames=3, seed=seed)
        videos.append(write_folder(frames, tmp_path / f"video{seed}"))
    missing = tmp_path / "video3.mp4"
    args = ["track-batch", *map(str, videos + [missing]), "--width", "2", "--length", "4",
            "-o", str(tmp_path / "out"), "--serial", "--no-progress"]
    assert hexbug(args) == 1  # one video failed
    assert "3 videos: 0 already tracked, 2 tracked now, 1 failed" in capsys.readouterr().out
    table, _ = read_results(tmp_path / "out")
    assert list(table["status"]) == ["ok", "ok", "failed"]
    assert table["error"].iloc[2].startswith("VideoError") and table["frames"].iloc[0] == 3
    for video in videos:
        direct = track_video(video, width=2, length=4, progress=False)
        batch = read_tracks(tmp_path / "out" / "tracks" / f"{video.name}.parquet")
        cols = ["frame", "node", "x", "y", "theta"]
        pd.testing.assert_frame_equal(batch[cols].reset_index(drop=True), direct[cols].reset_index(drop=True),
                                      check_exact=True)
    # a rerun skips the tracked videos and retries only the failed one
    assert hexbug(args) == 1
    assert "3 videos: 2 already tracked, 0 tracked now, 1 failed" in capsys.readouterr().out


def test_track_batch_rejects_two_videos_with_one_name(tmp_path):
    with pytest.raises(ParameterError, match=r"two videos share the name 'clip'"):
        track_batch([tmp_path / "a" / "clip.mp4", tmp_path / "b" / "clip.mp4"], tmp_path / "out", width=2,
                       length=4, serial=True)


def test_defaults_written_out_keep_task_ids_and_fmax_only_trims_the_stored_spectrum(tmp_path):
    base = tomllib.loads(SMOKE.read_text())
    explicit = {**base, "output": {**base["output"], "segment": 0.0, "density": False},
                "run": {**base["run"], "integrator": "euler"}}
    ids = [t.task_id for t in sw.expand_tasks(sw.parse_sweep(base))]
    assert ids == [t.task_id for t in sw.expand_tasks(sw.parse_sweep(explicit))]
    base["grid"]["Pi_over_omega2"] = [4.17]
    base["sweep"]["replicas"] = 1
    full = sw.run_sweep(sw.parse_sweep(base), tmp_path / "full", serial=True)
    base["output"]["spectrum_fmax"] = 0.01
    trimmed = sw.run_sweep(sw.parse_sweep(base), tmp_path / "trimmed", serial=True)
    assert trimmed.table["task_id"].iloc[0] != full.table["task_id"].iloc[0]
    assert trimmed.table["seed"].iloc[0] == full.table["seed"].iloc[0]  # same physics, same seed
    cols = ["rms_M_perp", "a1_ms", "peak_frequency", "peak_width", "regime"]
    pd.testing.assert_frame_equal(trimmed.table[cols], full.table[cols], check_exact=True)
    spec_full, spec_trim = full.curves["spectrum"], trimmed.curves["spectrum"]
    assert spec_trim["frequency"].max() <= 0.01 < spec_full["frequency"].max()
    np.testing.assert_array_equal(spec_trim["psd"], spec_full["psd"][spec_full["frequency"] <= 0.01])
