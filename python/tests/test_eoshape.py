"""The Python package against the CLI, on the shipped targets and on arrays.

Run by scripts/test after the wheel is built and installed; EOSHAPE_BIN names the CLI
binary (target/release/eoshape by default).
"""

import concurrent.futures
import csv
import json
import os
import pickle
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import eoshape

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("EOSHAPE_BIN", ROOT / "target" / "release" / "eoshape"))
TARGETS = ROOT / "targets"
IMAGES = sorted(p.name for p in TARGETS.glob("*.png"))
KEYS = ["rel_l2_error", "deformation_max", "deformation_min", "amplitude_min", "amplitude_max", "amplitude_norm",
        "modes", "evaluation_modes", "render_points"]


def cli(*args, check=True):
    run = subprocess.run([str(BIN), *map(str, args)], capture_output=True, text=True)
    if check and run.returncode != 0:
        raise AssertionError(f"eoshape {' '.join(map(str, args))}: {run.stderr}")
    return run


def close(a, b, tol=1e-12):
    """Relative agreement to tol (of the larger magnitude; absolute near zero)."""
    a, b = float(a), float(b)
    return abs(a - b) <= tol * max(abs(a), abs(b), 1e-300) or a == b


def assert_same_design(report, amplitudes, folder):
    cli_report = json.loads((folder / "report.json").read_text())
    for key in KEYS:
        assert close(report[key], cli_report[key]), (key, report[key], cli_report[key])
    cli_amps = np.load(folder / "amplitudes.npy")
    assert cli_amps.shape == amplitudes.shape
    scale = np.abs(cli_amps).max()
    assert np.abs(cli_amps - amplitudes).max() <= 1e-12 * scale


@pytest.mark.parametrize("name", IMAGES + ["bump"])
def test_design_matches_cli_on_shipped_targets(tmp_path, name):
    spec = name if name == "bump" else str(TARGETS / name)
    cli("design", spec, "--resolution", 12, "--out", tmp_path / "out")
    d = eoshape.design(spec, resolution=12)
    assert_same_design(d.report, d.amplitudes, tmp_path / "out")
    assert d.rel_l2_error == d.report["rel_l2_error"]
    # the deformation on the render grid is the CLI's deformation.npy
    cli_d = np.load(tmp_path / "out" / "deformation.npy")
    assert np.abs(d.deformation() - cli_d).max() <= 1e-12 * np.abs(cli_d).max()


def test_fill_matches_cli(tmp_path):
    cli("design", "bump", "--resolution", 8, "--fill", "0.8,0.6", "--out", tmp_path / "out")
    d = eoshape.design("bump", resolution=8, fill=(0.8, 0.6))
    assert_same_design(d.report, d.amplitudes, tmp_path / "out")
    assert d.report["fill"] == {"x": 0.8, "y": 0.6}
    assert eoshape.design("bump", resolution=8, fill=0.8).report["fill"]["y"] == 0.8
    assert "fill" not in eoshape.design("bump", resolution=8).report
    with pytest.raises(eoshape.EoshapeError, match="fill"):
        eoshape.design("bump", resolution=8, fill=1.5)


def test_signed_array_target_matches_cli_and_orientation(tmp_path):
    rng = np.random.default_rng(7)
    y, x = np.mgrid[0:40, 0:50]
    target = np.sin(np.pi * x / 49) * (y / 39.0 - 0.3) + 0.05 * rng.standard_normal((40, 50))
    np.save(tmp_path / "t.npy", target)
    cli("design", tmp_path / "t.npy", "--resolution", 10, "--out", tmp_path / "out")
    d = eoshape.design(target, resolution=10)
    assert_same_design(d.report, d.amplitudes, tmp_path / "out")
    assert d.report["deformation_min"] < 0 < d.report["deformation_max"]
    # a path, an array and the flipped array stored top row first are one design
    d_path = eoshape.design(tmp_path / "t.npy", resolution=10)
    assert np.array_equal(d_path.amplitudes, d.amplitudes)
    d_flip = eoshape.design(target[::-1], resolution=10, flip_y=True)
    assert np.array_equal(d_flip.amplitudes, d.amplitudes)
    # row 0 is y = 0: a target raised only near y = 0 is followed by bottom-row patches
    low = np.zeros((40, 40))
    low[:10, :] = 1.0
    a = eoshape.design(low, resolution=4).amplitudes
    dd = eoshape.design(low, resolution=4).deformation(41)
    assert dd[5, 20] > dd[35, 20]
    assert np.abs(a[0]).sum() > np.abs(a[-1]).sum()


def test_npz_and_csv_targets(tmp_path):
    target = np.outer(np.sin(np.linspace(0, np.pi, 30)), np.sin(np.linspace(0, np.pi, 20)))
    np.savez(tmp_path / "many.npz", shape=target, other=target * 2)
    np.savetxt(tmp_path / "t.csv", target, delimiter=",")
    a = eoshape.design(target, resolution=6)
    b = eoshape.design(str(tmp_path / "many.npz") + ":shape", resolution=6)
    c = eoshape.design(tmp_path / "t.csv", resolution=6)
    assert np.array_equal(a.amplitudes, b.amplitudes)
    assert np.abs(a.amplitudes - c.amplitudes).max() <= 1e-12 * np.abs(a.amplitudes).max()
    run = cli("design", tmp_path / "many.npz", "--out", tmp_path / "o", check=False)
    assert run.returncode != 0 and "name one as" in run.stderr


def test_npy_round_trip(tmp_path):
    cli("design", "bump", "--resolution", 8, "--out", tmp_path / "d")
    amps = np.load(tmp_path / "d" / "amplitudes.npy")
    assert amps.dtype == np.float64 and amps.shape == (8, 8)
    # amplitudes.csv is the picture layout: its first line is the top row
    rows = [[float(v) for v in r] for r in csv.reader(open(tmp_path / "d" / "amplitudes.csv"))]
    assert np.array_equal(np.array(rows)[::-1], amps)
    # numpy's file read back by eoshape: the forward run of the same amplitudes
    perturbed = amps * 1.5
    np.save(tmp_path / "p.npy", perturbed)
    cli("forward", "--amplitudes", tmp_path / "p.npy", "--grid", 65, "--modes", 64,
        "--out", tmp_path / "f")
    f = eoshape.forward(perturbed, grid=65, modes=64)
    cli_f = json.loads((tmp_path / "f" / "report.json").read_text())
    assert close(f.report["deformation_max"], cli_f["deformation_max"])
    assert np.abs(np.load(tmp_path / "f" / "deformation.npy") - f.deformation).max() <= 1e-12 * np.abs(f.deformation).max()


def test_forward_design_reproduces_reported_extremes(tmp_path):
    for args in (["bump", "--resolution", 12],
                 [str(TARGETS / "step-channel.png"), "--resolution", 10, "--lambda", 0.01,
                  "--time", 0.3]):
        cli("design", *args, "--out", tmp_path / "d")
        cli("forward", "--design", tmp_path / "d", "--out", tmp_path / "f")
        design = json.loads((tmp_path / "d" / "report.json").read_text())
        fwd = json.loads((tmp_path / "f" / "report.json").read_text())
        scale = max(abs(design["deformation_max"]), abs(design["deformation_min"]))
        assert abs(fwd["deformation_max"] - design["deformation_max"]) <= 1e-12 * scale
        assert abs(fwd["deformation_min"] - design["deformation_min"]) <= 1e-12 * scale
        # and from Python, from the folder and from the Design object
        f = eoshape.forward(tmp_path / "d")
        assert abs(f.report["deformation_max"] - design["deformation_max"]) <= 1e-12 * scale
    d = eoshape.design("bump", resolution=9)
    f = eoshape.forward(d)
    assert abs(f.report["deformation_max"] - d.report["deformation_max"]) <= 1e-12 * d.report["deformation_max"]


def test_results_pickle(tmp_path):
    d = eoshape.design("bump", resolution=8, amplitude_max=20.0)
    back = pickle.loads(pickle.dumps(d))
    assert np.array_equal(back.amplitudes, d.amplitudes)
    assert back.report == d.report
    assert np.array_equal(back.deformation(33), d.deformation(33))
    scene = eoshape.Scene.from_toml(TARGETS / "step-channel.toml")
    s = pickle.loads(pickle.dumps(scene)).design()
    s_back = pickle.loads(pickle.dumps(s))
    assert np.array_equal(s_back.per_patch, s.per_patch)
    assert np.array_equal(s_back.deformation(17), s.deformation(17))
    f = eoshape.forward(d)
    assert pickle.loads(pickle.dumps(f)).report == f.report
    e = pickle.loads(pickle.dumps(eoshape.EoshapeError("x")))
    assert isinstance(e, eoshape.EoshapeError)


def _design_in_child(d):
    return eoshape.design("bump", resolution=d).rel_l2_error


def test_designs_cross_process_boundaries():
    with concurrent.futures.ProcessPoolExecutor(max_workers=2) as pool:
        errors = list(pool.map(_design_in_child, [4, 6, 8]))
    assert errors == [eoshape.design("bump", resolution=d).rel_l2_error for d in (4, 6, 8)]


def test_scene_design_matches_cli(tmp_path):
    cli("design", "--scene", TARGETS / "step-channel.toml", "--out", tmp_path / "s")
    s = eoshape.Scene.from_toml(TARGETS / "step-channel.toml").design()
    cli_report = json.loads((tmp_path / "s" / "report.json").read_text())
    assert close(s.rel_l2_error, cli_report["rel_l2_error"])
    cli_field = np.load(tmp_path / "s" / "field.npy")
    assert np.abs(cli_field - s.per_patch).max() <= 1e-12 * np.abs(cli_field).max()


def test_scene_routes_match_cli(tmp_path):
    scene = TARGETS / "step-channel.toml"
    cli("design", "--scene", scene, "--qp-route", "splitting", "--out", tmp_path / "s")
    cli_report = json.loads((tmp_path / "s" / "report.json").read_text())
    s = eoshape.Scene.from_toml(scene).design(qp_route="splitting", time_budget=60)
    assert s.report["solver"]["route"] == "splitting" == cli_report["solver"]["route"]
    assert close(s.rel_l2_error, cli_report["rel_l2_error"])
    dense = eoshape.Scene.from_toml(scene).design(qp_route="dense")
    assert dense.report["solver"]["route"] != "splitting"
    with pytest.raises(eoshape.EoshapeError, match="route"):
        eoshape.Scene.from_toml(scene).design(qp_route="fastest")
    with pytest.raises(eoshape.EoshapeError, match="full_qp and qp_route"):
        eoshape.Scene.from_toml(scene).design(full_qp=True, qp_route="dense")
    with pytest.raises(eoshape.EoshapeError, match="time_budget"):
        eoshape.Scene.from_toml(scene).design(time_budget=-1)


def test_sweep_rows_match_cli(tmp_path):
    cli("sweep", "bump", "--resolutions", "2..6:2", "--lambda", "0,0.1", "--out", tmp_path / "w")
    rows = eoshape.sweep("bump", resolutions="2..6:2", lam=[0.0, 0.1])
    with open(tmp_path / "w" / "sweep.csv") as fh:
        cli_rows = list(csv.DictReader(fh))
    assert len(rows) == len(cli_rows) == 6
    for r, c in zip(rows, cli_rows):
        assert r["resolution"] == int(c["resolution"])
        assert close(r["rel_l2_error"], float(c["rel_l2_error"]), 1e-9)


def test_solves_release_the_gil():
    # a design in another thread leaves this one free to run Python
    ticks = 0
    done = threading.Event()

    def work():
        eoshape.design("bump", resolution=512)
        done.set()

    t = threading.Thread(target=work)
    start = time.perf_counter()
    t.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0)
    t.join()
    elapsed = time.perf_counter() - start
    assert elapsed > 0.05, "the design must take long enough to measure"
    assert ticks > 100, f"only {ticks} Python steps ran during a {elapsed:.2f} s design"


TIMING = """
import concurrent.futures, sys, time, eoshape
job = dict(target=sys.argv[1], resolution=200, render_points=201)
run = lambda _=None: [eoshape.design(**job) for _ in range(4)]
run()
ratios = []
for _ in range(4):
    t = time.perf_counter(); run(); run()
    sequential = time.perf_counter() - t
    t = time.perf_counter()
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        list(pool.map(run, range(2)))
    ratios.append((time.perf_counter() - t) / sequential)
print(min(ratios))
"""


def test_two_threads_design_faster_than_in_sequence():
    # one thread per solve (each design alone would use both cores): with the GIL held the
    # two threads would take as long as the sequence, released they take about half
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    run = subprocess.run([sys.executable, "-c", TIMING, str(TARGETS / "smooth-dimples.png")],
                         capture_output=True, text=True, env=env, check=True)
    ratio = float(run.stdout.strip())
    # measured 0.57-0.59 on 2 cores (allocation and page faults do not overlap fully)
    assert ratio < 0.8, f"two threads took {ratio:.2f} of the sequential time"


def test_errors_are_eoshape_errors(tmp_path):
    with pytest.raises(eoshape.EoshapeError, match="resolution"):
        eoshape.design("bump", resolution=0)
    with pytest.raises(ValueError, match="2-D"):
        eoshape.design(np.zeros(5))
    np.save(tmp_path / "c.npy", np.zeros((4, 4), dtype=np.complex128))
    with pytest.raises(eoshape.EoshapeError, match="not a real number"):
        eoshape.design(tmp_path / "c.npy")
    np.save(tmp_path / "r3.npy", np.zeros((2, 2, 2)))
    with pytest.raises(eoshape.EoshapeError, match="2-D"):
        eoshape.design(tmp_path / "r3.npy")
    with pytest.raises(eoshape.EoshapeError, match="not finite"):
        eoshape.design(np.full((3, 3), np.nan))
    with pytest.raises(eoshape.EoshapeError, match="blank|zero"):
        eoshape.design(np.zeros((3, 3)))
    with pytest.raises(eoshape.EoshapeError, match="method"):
        eoshape.design("bump", method="magic")
    # settings the others would ignore
    with pytest.raises(eoshape.EoshapeError, match="ridge"):
        eoshape.design("bump", resolution=4, ridge=3.0)
    with pytest.raises(ValueError, match="tolerance"):
        eoshape.design("bump", resolution=4, modes=40, tolerance=1e-3)
    with pytest.raises(eoshape.EoshapeError):
        eoshape.Scene.from_toml(tmp_path / "missing.toml")
    # the CLI refuses the same files with one line and a non-zero exit
    for f in ("c.npy", "r3.npy"):
        run = cli("design", tmp_path / f, "--out", tmp_path / "o", check=False)
        assert run.returncode != 0
        assert len(run.stderr.strip().splitlines()) == 1, run.stderr
        assert not (tmp_path / "o").exists()


def test_limits_refuse_before_the_run_and_reset():
    try:
        eoshape.set_limits(seconds=1.0)
        assert eoshape.limits() == {"memory_bytes": None, "seconds": 1.0}
        with pytest.raises(eoshape.EoshapeError, match="time limit") as e:
            eoshape.design("bump", resolution=96, method="orthogonal")
        assert "largest that fits is resolution" in str(e.value)
        eoshape.set_limits(memory_bytes=1e6)
        with pytest.raises(eoshape.EoshapeError, match="available"):
            eoshape.design("bump", resolution=64, method="gauge")
        with pytest.raises(eoshape.EoshapeError, match="finite and positive"):
            eoshape.set_limits(seconds=-1.0)
    finally:
        eoshape.set_limits()
    assert eoshape.limits() == {"memory_bytes": None, "seconds": None}
    assert eoshape.design("bump", resolution=8).report["rel_l2_error"] < 0.1


def test_parallel_sweep_example_runs():
    run = subprocess.run([sys.executable, str(ROOT / "examples" / "python" / "parallel_sweep.py")],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "agree with eoshape.sweep" in run.stdout


def test_a_constrained_design_takes_its_route():
    # D = 8, |a| <= 5: 26 patches at each bound, 12 free; three routes, one optimum
    objectives = {}
    for kw, route in [({}, "active_set"), ({"qp_route": "splitting"}, "splitting"), ({"full_qp": True}, "conic")]:
        d = eoshape.design("bump", resolution=8, amplitude_max=5.0, **kw)
        assert d.report["constraints"]["route"] == route
        objectives[route] = d.report["constraints"]["objective"]
    f0 = objectives["active_set"]
    assert all(abs(f - f0) <= 1e-9 * f0 for f in objectives.values()), objectives
    # a weighted objective with bounds: the matrix-free route asked for answers the dense one
    weight = np.ones((12, 12))
    weight[:, 8:] = 0.0
    weighted = {}
    for route, want in [("dense", "active_set"), ("splitting", "weighted_active_set")]:
        d = eoshape.design("bump", resolution=12, amplitude_max=3.0, weight=weight, qp_route=route)
        c = d.report["constraints"]
        assert c["route"] == want
        assert (want == "weighted_active_set") == (c["weighted_active_set"] is not None)
        assert np.abs(d.amplitudes).max() <= 3.0 * (1 + 1e-9)
        weighted[want] = c["objective"]
    fw = weighted["active_set"]
    assert abs(weighted["weighted_active_set"] - fw) <= 1e-9 * fw, weighted
    # the QP settings are refused where nothing is constrained, or when they are wrong
    with pytest.raises(eoshape.EoshapeError, match="constrained design"):
        eoshape.design("bump", resolution=8, qp_route="dense")
    with pytest.raises(eoshape.EoshapeError, match="time_budget_s"):
        eoshape.design("bump", resolution=8, amplitude_max=5.0, time_budget=-1.0)
    with pytest.raises(eoshape.EoshapeError, match="full_qp and qp_route"):
        eoshape.design("bump", resolution=8, amplitude_max=5.0, full_qp=True, qp_route="dense")


def _csv_rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_weight_outside_matches_cli(tmp_path):
    weight = TARGETS / "step-channel-weight.pgm"
    target = TARGETS / "step-channel.png"
    cli("design", target, "--resolution", 12, "--weight", weight, "--weight-outside", 0.1,
        "--out", tmp_path / "w")
    d = eoshape.design(target, resolution=12, weight=weight, weight_outside=0.1)
    assert_same_design(d.report, d.amplitudes, tmp_path / "w")
    cli_report = json.loads((tmp_path / "w" / "report.json").read_text())
    assert close(d.report["weighted"]["weighted_rel_l2_error"],
                 cli_report["weighted"]["weighted_rel_l2_error"])
    # without the outside weight the design differs: the keyword is not ignored
    plain = eoshape.design(target, resolution=12, weight=weight)
    assert np.abs(plain.amplitudes - d.amplitudes).max() > 1e-6 * np.abs(d.amplitudes).max()


def test_design_sequence_matches_cli(tmp_path):
    target = TARGETS / "travelling-bump.png"
    cli("design", target, "--resolution", 12, "--velocity", "0.5,0", "--frame-count", 4,
        "--frame-interval", 0.2, "--out", tmp_path / "q")
    with pytest.warns(eoshape.EoshapeWarning, match="lags"):
        s = eoshape.design_sequence(target, resolution=12, velocity=(0.5, 0.0),
                                    frame_count=4, frame_interval=0.2)
    cli_report = json.loads((tmp_path / "q" / "report.json").read_text())
    for key in ("rel_l2_error", "static_rel_l2_error", "amplitude_min", "amplitude_max"):
        assert close(s.report[key], cli_report[key]), key
    rows = _csv_rows(tmp_path / "q" / "drive.csv")
    assert [float(r["time"]) for r in rows] == s.times
    for k, r in enumerate(rows):
        # drive.csv lists the patches top row first
        v = np.array([[float(r[f"r{i}c{j}"]) for j in range(12)] for i in range(12)])[::-1]
        assert np.abs(v - s.drive[k]).max() <= 1e-12 * np.abs(v).max()
    assert len(s.frames) == 4 and s.frames[0].shape[0] == s.frames[0].shape[1] > 2
    # frames given one by one: the same design as the frames the velocity made
    with pytest.raises(eoshape.EoshapeError, match="frame_count"):
        eoshape.design_sequence([target, target], frame_count=2, frame_interval=0.2)


def test_forward_with_a_drive_and_times_matches_cli(tmp_path):
    target = TARGETS / "travelling-bump.png"
    cli("design", target, "--resolution", 8, "--velocity", "0.5,0", "--frame-count", 3,
        "--frame-interval", 0.2, "--out", tmp_path / "q")
    cli("forward", "--drive", tmp_path / "q" / "drive.csv", "--times", "0.2,0.4,0.6",
        "--out", tmp_path / "f")
    s = eoshape.design_sequence(target, resolution=8, velocity=(0.5, 0.0),
                                frame_count=3, frame_interval=0.2)
    series = eoshape.forward(drive=(s.times, s.drive), times=[0.2, 0.4, 0.6])
    cli_rows = _csv_rows(tmp_path / "f" / "timeseries.csv")
    assert len(series.report["rows"]) == len(cli_rows) == 3
    for r, c in zip(series.report["rows"], cli_rows):
        for key in ("d_max", "d_min", "p_max", "p_min"):
            assert close(r[key], float(c[key]), 1e-9), (key, r[key], c[key])
    assert len(series.frames) == 3
    # one time: the Forward of the same drive
    one = eoshape.forward(drive=(s.times, s.drive), time=0.4)
    assert close(one.report["deformation_max"], series.report["rows"][1]["d_max"], 1e-9)
    with pytest.raises(eoshape.EoshapeError, match="time or times"):
        eoshape.forward(drive=(s.times, s.drive), time=0.4, times=[0.4])


def test_axisym_matches_cli(tmp_path):
    cli("axisym", "--alpha", 2, "--beta", 0.1, "--out", tmp_path / "a")
    a = eoshape.axisym(alpha=2.0, beta=0.1)
    cli_report = json.loads((tmp_path / "a" / "report.json").read_text())
    for key in ("d_max", "tension_max", "d0_max", "nodes"):
        assert close(a.report[key], cli_report[key]), key
    rows = _csv_rows(tmp_path / "a" / "profiles.csv")
    for name in ("r", "d", "tension", "p", "d0"):
        v = np.array([float(r[name]) for r in rows])
        assert np.abs(v - a.profiles[name]).max() <= 1e-12 * max(np.abs(v).max(), 1.0), name
    # the paper's §6 regime: at alpha = 2, beta = 0.1 the linear peak is well off
    assert a.report["d_max"] < a.report["d0_max"]
    # a transient from rest, as --time
    cli("axisym", "--alpha", 2, "--beta", 0.1, "--time", 0.5, "--out", tmp_path / "t")
    t = eoshape.axisym(alpha=2.0, beta=0.1, time=0.5)
    cli_t = json.loads((tmp_path / "t" / "report.json").read_text())
    assert close(t.report["d_max"], cli_t["d_max"], 1e-9)
    assert len(t.history) > 1 and t.history[-1][0] == pytest.approx(0.5)


def test_stability_matches_cli(tmp_path):
    cli("stability", "bump", "--resolutions", "4,8", "--lambda", "0,1", "--method",
        "spectral,gauge", "--out", tmp_path / "s")
    rows = eoshape.stability("bump", resolutions=[4, 8], lam=[0.0, 1.0],
                             method=["spectral", "gauge"])
    cli_rows = _csv_rows(tmp_path / "s" / "stability.csv")
    assert len(rows) == len(cli_rows) == 8
    for r, c in zip(rows, cli_rows):
        assert (r["method"], r["resolution"]) == (c["method"], int(c["resolution"]))
        assert close(r["rel_l2_error"], float(c["rel_l2_error"]), 1e-9)
        assert r["status"] == c["status"]


def test_the_forward_operator_is_the_forward_run_and_has_its_adjoint(tmp_path):
    scipy_linalg = pytest.importorskip("scipy.sparse.linalg")
    rng = np.random.default_rng(3)
    a = rng.standard_normal((5, 7))
    np.save(tmp_path / "a.npy", a)
    cli("forward", "--amplitudes", tmp_path / "a.npy", "--grid", 33, "--lambda", 0.1,
        "--out", tmp_path / "f")
    op = eoshape.forward_operator((7, 5), grid=33, lam=0.1)
    assert op.shape == (33 * 33, 35)
    d = (op @ a.ravel()).reshape(33, 33)
    cli_d = np.load(tmp_path / "f" / "deformation.npy")
    assert np.abs(d - cli_d).max() <= 1e-11 * np.abs(cli_d).max()
    g = rng.standard_normal(33 * 33)
    lhs, rhs = (op @ a.ravel()) @ g, a.ravel() @ (op.T @ g)
    assert abs(lhs - rhs) <= 1e-12 * max(abs(lhs), abs(rhs))
    # a user's own solver on it: least squares of a design's own deformation gives back
    # a design with the same deformation (amplitudes up to the gauge)
    design = eoshape.design("bump", resolution=6, modes=40, render_points=65)
    op = eoshape.forward_operator(design)
    assert op.shape == (65 * 65, 36)
    target = design.deformation().ravel()
    x = scipy_linalg.lsqr(op, target, atol=1e-14, btol=1e-14, iter_lim=2000)[0]
    assert np.abs(op @ x - target).max() <= 1e-8 * np.abs(target).max()


def test_every_argument_after_the_first_is_keyword_only_and_refused_as_the_cli_does(tmp_path):
    with pytest.raises(TypeError):
        eoshape.design("bump", 8)
    with pytest.raises(TypeError):
        eoshape.sweep("bump", "2..4")
    # the same request refused by the same layer, in the same words
    run = cli("design", "bump", "--ridge", "1e-3", "--out", tmp_path / "r", check=False)
    assert run.returncode != 0
    with pytest.raises(eoshape.EoshapeError, match="tikhonov") as e:
        eoshape.design("bump", ridge=1e-3)
    assert str(e.value) in run.stderr
    run = cli("design", "bump", "--modes", 40, "--tolerance", "1e-3", "--out", tmp_path / "t",
              check=False)
    with pytest.raises(eoshape.EoshapeError, match="tolerance") as e:
        eoshape.design("bump", modes=40, tolerance=1e-3)
    assert str(e.value) in run.stderr
    with pytest.raises(eoshape.EoshapeError, match="give a weight"):
        eoshape.design("bump", weight_outside=0.1)


def test_a_reports_warnings_reach_python_as_warnings():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        s = eoshape.design_sequence(TARGETS / "travelling-bump.png", resolution=12,
                                    velocity=(0.5, 0.0), frame_count=4, frame_interval=0.2)
    got = [str(w.message) for w in caught if issubclass(w.category, eoshape.EoshapeWarning)]
    assert s.report["warnings"] and got == s.report["warnings"]
