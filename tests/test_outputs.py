"""Result files, show/verify/plot, interruption safety and batch sweeps."""
import json
import signal
import subprocess
import sys
import threading
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from conftest import CONFIGS

from auvplan.cli import cli
from auvplan.config.loader import load_mission, with_overrides
from auvplan.methods.nlp.method import solve_nlp
from auvplan.methods.stpp.method import solve_stpp
from auvplan.outputs.hdf5 import read_result, write_result

SURVEY = CONFIGS / "survey_dive_turn.yaml"
PROVENANCE = ("auvplan_version", "python_version", "numpy_version", "scipy_version",
              "pyomo_version", "casadi_version", "cyipopt_version", "h5py_version",
              "hdf5_version", "ipopt_version", "command", "created", "host", "inputs",
              "inputs_sha256")


@pytest.fixture(scope="module")
def results():
    mission = load_mission(SURVEY)
    nlp = solve_nlp(mission, with_overrides(mission.nlp, refine=(40,)))
    stpp = solve_stpp(mission, with_overrides(mission.stpp, switches=2, starts=2), nlp=nlp)
    assert nlp.converged and stpp.converged
    return mission, nlp, stpp


def test_round_trip_both_kinds(results, tmp_path):
    _, nlp, stpp = results
    for res in (nlp, stpp):
        path = write_result(tmp_path / f"{res.method}.h5", res)
        back = read_result(path)
        assert type(back) is type(res) and back.status == res.status
        assert back.final_time == res.final_time
        for name in ("time", "state", "control"):
            np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
        assert back.mission == res.mission
    back = read_result(tmp_path / "nlp.h5")
    assert back.start == nlp.start and back.warnings == nlp.warnings
    assert back.levels[0].starts == nlp.levels[0].starts and len(nlp.levels[0].starts) == 4
    for a, b in zip(back.levels, nlp.levels):
        assert (a.winner, a.nodes) == (b.winner, b.nodes)
        np.testing.assert_array_equal([a.step_ratio, a.time_error, a.flight_error],
                                      [b.step_ratio, b.time_error, b.flight_error])
    assert back.stiffness == nlp.stiffness
    res = CliRunner().invoke(cli, ["show", str(tmp_path / "nlp.h5")])
    assert f"cold start  '{nlp.start}' won" in res.stdout
    back = read_result(tmp_path / "stpp.h5")
    np.testing.assert_array_equal(back.durations, stpp.durations)
    np.testing.assert_array_equal(back.thrusts, stpp.thrusts)
    assert back.terminal_error == stpp.terminal_error and back.starts == stpp.starts
    back = read_result(tmp_path / "nlp.h5")
    np.testing.assert_array_equal(back.costate, nlp.costate)
    assert back.structure == nlp.structure and back.levels[0].nodes == 40


def test_provenance_and_schema(results, tmp_path):
    mission, nlp, _ = results
    path = write_result(tmp_path / "n.h5", nlp)
    with h5py.File(path) as fh:
        for key in PROVENANCE:
            assert key in fh.attrs, key
        assert list(fh.attrs["inputs"]) == [str(SURVEY), str(CONFIGS / "survey_auv.yaml")]
        import hashlib
        assert fh.attrs["inputs_sha256"][0] == hashlib.sha256(SURVEY.read_bytes()).hexdigest()
        state = fh["trajectory/state"]
        assert state.dims[0][0].name == "/trajectory/time"      # dimension scale attached
        assert fh["trajectory/control"].dims[0][0].name == "/trajectory/control_time"
        assert fh["trajectory/time"].attrs["units"] == "s"


def test_show_prints_summary_and_json(results, tmp_path):
    _, _, stpp = results
    path = write_result(tmp_path / "s.h5", stpp)
    res = CliRunner().invoke(cli, ["show", str(path), "--json"])
    assert res.exit_code == 0, res.stderr
    info = json.loads(res.stdout)
    assert info["method"] == "stpp" and info["switches"] == 2 and len(info["arcs"]) == 3
    assert info["provenance"]["auvplan_version"]
    res = CliRunner().invoke(cli, ["show", str(path)])
    assert "terminal error" in res.stdout and "arc" in res.stdout


def test_verify_good_and_tampered(results, tmp_path):
    _, _, stpp = results
    path = write_result(tmp_path / "s.h5", stpp)
    res = CliRunner().invoke(cli, ["verify", str(path), "--json"])
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["terminal_error"] < 1e-7
    with h5py.File(path, "r+") as fh:
        fh["arcs/thrust"][1, 0] += 1.0          # one thrust value changed by 1 N
    res = CliRunner().invoke(cli, ["verify", str(path), "--json"])
    assert res.exit_code == 3
    assert json.loads(res.stdout)["terminal_error"] > 1e-3


def test_plot_draws_the_stored_trajectories(results, tmp_path):
    """Each state panel holds each result's stored trajectory, each control panel its
    control (NLP intervals as steps) between dashed bounds; the file is a picture; and
    pyplot is not touched (the caller's backend and figures are its own).
    """
    import matplotlib
    import matplotlib.image
    import matplotlib.pyplot as plt

    from auvplan.outputs.plots import plot_results

    _, nlp, stpp = results
    backend, figures = matplotlib.get_backend(), plt.get_fignums()
    fig = plot_results([nlp, stpp], tmp_path / "f.png")
    assert matplotlib.get_backend() == backend and plt.get_fignums() == figures
    assert len(fig.axes) == 18 and all(ax.get_ylabel() for ax in fig.axes)
    for i, ax in enumerate(fig.axes[:12]):
        drawn = ax.get_lines()
        for line, res in zip(drawn[:2], (nlp, stpp)):
            np.testing.assert_array_equal(line.get_xdata(), res.time)
            np.testing.assert_array_equal(line.get_ydata(), res.state[:, i])
    vehicle = nlp.mission.vehicle
    for j, ax in enumerate(fig.axes[12:]):
        drawn = ax.get_lines()
        np.testing.assert_array_equal(drawn[0].get_xdata(), np.repeat(nlp.time, 2)[1:-1])
        np.testing.assert_array_equal(drawn[0].get_ydata(), np.repeat(nlp.control[:, j], 2))
        np.testing.assert_array_equal(drawn[1].get_ydata(), stpp.control[:, j])
        assert [tuple(line.get_ydata()) for line in drawn[2:]] == [
            (vehicle.thrust_min[j],) * 2, (vehicle.thrust_max[j],) * 2]
    picture = matplotlib.image.imread(tmp_path / "f.png")
    assert picture.ndim == 3 and picture.shape[0] > 500 and picture[..., :3].std() > 0.05
    a, b = write_result(tmp_path / "a.h5", nlp), write_result(tmp_path / "b.h5", stpp)
    res = CliRunner().invoke(cli, ["plot", str(a), "--compare", str(b), "-o",
                                   str(tmp_path / "c.svg")])
    assert res.exit_code == 0
    assert (tmp_path / "c.svg").read_text().lstrip().startswith("<?xml")


def test_results_open_in_xarray_with_named_dimensions(results, tmp_path):
    """Issue: xarray.open_dataset(..., group="trajectory", engine="h5netcdf") failed
    with "mixing of labeled and unlabeled dimensions"; now every axis is labelled.
    """
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    from auvplan.config.loader import CONTROL_NAMES, CONTROL_UNITS, STATE_NAMES, STATE_UNITS

    _, nlp, stpp = results
    for res in (nlp, stpp):
        path = write_result(tmp_path / f"{res.method}.h5", res)
        back = read_result(path)
        with xr.open_dataset(path, group="trajectory", engine="h5netcdf") as ds:
            assert ds["state"].dims == ("time", "state_component")
            assert list(ds["state_component"].values) == list(STATE_NAMES)
            assert list(ds["thrust_component"].values) == list(CONTROL_NAMES)
            assert list(ds["state"].attrs["units"]) == list(STATE_UNITS)
            assert list(ds["control"].attrs["units"]) == list(CONTROL_UNITS)
            assert ds["time"].attrs["units"] == "s"
            np.testing.assert_array_equal(ds["time"].values, back.time)
            np.testing.assert_array_equal(ds["state"].values, back.state)
            np.testing.assert_array_equal(ds["control"].values, back.control)
            # a component by its label, as a user would ask for it
            np.testing.assert_array_equal(ds["state"].sel(state_component="z").values,
                                          back.state[:, STATE_NAMES.index("z")])
            if res.method == "nlp":   # one thrust per interval, on its start time
                assert ds["control"].dims == ("control_time", "thrust_component")
                np.testing.assert_array_equal(ds["control_time"].values, back.time[:-1])
            else:                      # sampled on the dense trajectory
                assert ds["control"].dims == ("time", "thrust_component")
        with h5py.File(path) as fh:   # plain h5py keeps working
            np.testing.assert_array_equal(fh["trajectory/state"][()], back.state)


WRITER = """
import os, pickle, signal, sys
import h5py
from auvplan.outputs.hdf5 import write_result
res = pickle.load(open(sys.argv[1], "rb"))
at = int(sys.argv[3])
write_result(sys.argv[2], res)       # a complete file
calls = [0]
create = h5py.Group.create_dataset
def killing(self, *args, **kw):      # SIGKILL at the at-th dataset of the next write
    calls[0] += 1
    if calls[0] == at:
        os.kill(os.getpid(), signal.SIGKILL)
    return create(self, *args, **kw)
h5py.Group.create_dataset = killing
write_result(sys.argv[2], res)
"""


@pytest.mark.parametrize("at", [1, 6, 12])
def test_killed_writer_never_leaves_a_corrupt_file(results, tmp_path, at):
    """A writer killed (SIGKILL, nothing runs after it) inside a write, at its first and
    later datasets: the target is still the complete earlier file, the one temporary
    left is the killed writer's, and the next write removes it.
    """
    from conftest import pickled_large_copy

    pkl = tmp_path / "r.pkl"
    big = pickled_large_copy(results[1], 20, pkl)
    target = tmp_path / "out" / "r.h5"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(pkl), str(target), str(at)],
                            stderr=subprocess.PIPE, text=True)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == -signal.SIGKILL, err
    np.testing.assert_array_equal(read_result(target).state, big.state)
    leftovers = [p.name for p in target.parent.iterdir() if p.name.startswith(".")]
    assert leftovers == [f".r.h5.tmp-{proc.pid}"]      # the killed write's temporary
    write_result(target, big)                            # a later run cleans it up
    assert [p.name for p in target.parent.iterdir()] == ["r.h5"]


@pytest.mark.parametrize("sig,ready", [
    (signal.SIGTERM, "cold start 'tilt++0'"),   # while the cold starts run (workers)
    (signal.SIGINT, "cold start 'tilt++0'"),
    (signal.SIGTERM, "N = 3000: warm start"),   # while a warm level runs (this process)
])
def test_signal_during_solve_leaves_nothing(tmp_path, sig, ready):
    """The signal is sent when the progress line ``ready`` appears: the solve of that
    stage is then under way (N = 1000 cold starts, N = 3000 warm level: each several
    seconds of Ipopt iterations), whatever this machine's speed.
    """
    proc = subprocess.Popen([sys.executable, "-m", "auvplan", "nlp", "--refine",
                             "1000,3000", "-o", "r.h5"], cwd=tmp_path,
                            stderr=subprocess.PIPE, text=True)
    seen = []
    for line in proc.stderr:
        seen.append(line)
        if ready in line:
            proc.send_signal(sig)
            break
    assert any(ready in line for line in seen), "".join(seen)
    proc.wait(timeout=60)
    # the rest of stderr: a worker that outlived the parent would hold the pipe open,
    # so read it in a thread and fail instead of hanging
    rest = []
    reader = threading.Thread(target=lambda: rest.append(proc.stderr.read()), daemon=True)
    reader.start()
    reader.join(60)
    assert not reader.is_alive(), "a worker outlived the interrupted parent"
    err = "".join(seen) + rest[0]
    assert proc.returncode == 128 + sig, err
    assert f"interrupted ({signal.Signals(sig).name})" in err.strip().splitlines()[-1]
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def _sweep_missions(tmp_path):
    paths = []
    for name, src in (("m-survey", SURVEY), ("m-paper", CONFIGS / "paper_mission.yaml")):
        data = yaml.safe_load(src.read_text())
        data["vehicle"] = str(CONFIGS / data["vehicle"])
        data["name"] = name
        data["nlp"] = {"nodes": 40}
        data["stpp"] = {"starts": 2}
        p = tmp_path / f"{name}.yaml"
        p.write_text(yaml.safe_dump(data))
        paths.append(str(p))
    return paths


def _arcs(directory):
    out = {}
    for f in sorted(Path(directory).glob("*-stpp*.h5")):
        with h5py.File(f) as fh:
            out[f.name] = (fh["arcs/duration"][()], fh["arcs/thrust"][()])
    return out


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sweep")
    missions = _sweep_missions(tmp)
    runner = CliRunner()
    serial = runner.invoke(cli, ["sweep", *missions, "-p", "1-2", "-o", str(tmp / "a"),
                                 "--json", "-q"])
    parallel = runner.invoke(cli, ["sweep", *missions, "-p", "1-2", "-o", str(tmp / "b"),
                                   "--jobs", "2", "--json", "-q"])
    return tmp, missions, serial, parallel


def test_sweep_serial_and_parallel_are_identical(sweeps):
    tmp, _, serial, parallel = sweeps
    assert serial.exit_code == 0, serial.stderr
    assert parallel.exit_code == 0, parallel.stderr
    rows_a = [json.loads(l) for l in serial.stdout.splitlines()]
    rows_b = [json.loads(l) for l in parallel.stdout.splitlines()]
    assert len(rows_a) == 6

    def key(r):
        return r["mission"], str(r["p"]), r["final_time"], r["status"]

    assert [key(r) for r in rows_a] == [key(r) for r in rows_b]
    a, b = _arcs(tmp / "a"), _arcs(tmp / "b")
    assert a.keys() == b.keys() and len(a) == 4
    for k in a:
        np.testing.assert_array_equal(a[k][0], b[k][0])
        np.testing.assert_array_equal(a[k][1], b[k][1])
    assert (tmp / "a" / "summary.csv").read_text().count("\n") == 7
    from auvplan.batch.sweep import SweepRow, write_summary

    fig = write_summary([SweepRow(**{k: float("nan") if v is None else v for k, v in r.items()})
                         for r in rows_a], tmp / "again")   # the summary figure: T against p
    for line in fig.axes[0].get_lines():
        mission = line.get_label()
        if mission.startswith("_"):                  # the dashed NLP bound
            continue
        mine = [r for r in rows_a if r["mission"] == mission and r["p"] != "nlp"]
        np.testing.assert_array_equal(line.get_xdata(), [r["p"] for r in mine])
        np.testing.assert_array_equal(line.get_ydata(), [r["final_time"] for r in mine])


def test_sweep_resume_solves_only_what_is_missing(sweeps):
    tmp, missions, _, _ = sweeps
    out = tmp / "a"
    (out / "m-paper-stpp2.h5").unlink()
    before = {p.name: p.stat().st_mtime_ns for p in out.glob("*.h5")}
    res = CliRunner().invoke(cli, ["sweep", *missions, "-p", "1-2", "-o", str(out),
                                   "--resume", "--json", "-q"])
    assert res.exit_code == 0, res.stderr
    rows = [json.loads(l) for l in res.stdout.splitlines()]
    assert sum(r["message"] == "reused" for r in rows) == 5
    after = {p.name: p.stat().st_mtime_ns for p in out.glob("*.h5")}
    assert "m-paper-stpp2.h5" in after
    assert all(after[k] == v for k, v in before.items())


def test_a_resumed_sweep_gives_the_one_mission_left_its_own_workers(sweeps, monkeypatch):
    """``sweep --jobs 2 --resume`` with one mission complete: that one takes no process,
    and the other is solved in this process with its own workers for the starts
    (inner_jobs None), not as one process of a pool; the rows are the serial sweep's.
    """
    from auvplan.batch import sweep as sw
    from auvplan.config.loader import load_mission

    tmp, missions, serial, _ = sweeps
    out = tmp / "a"
    (out / "m-paper-stpp2.h5").unlink()
    calls, real = [], sw.mission_cases

    def recorded(mission, *args, inner_jobs=None, **kw):
        calls.append((mission.name, inner_jobs))
        return real(mission, *args, inner_jobs=inner_jobs, **kw)

    monkeypatch.setattr(sw, "mission_cases", recorded)
    rows = sw.run_sweep([load_mission(m) for m in missions], [1, 2], out, jobs=2,
                        resume=True)
    assert calls == [("m-survey", None), ("m-paper", None)]
    assert [r.message for r in rows].count("reused") == 5

    def key(r):
        return r["mission"], str(r["p"]), r["final_time"], r["status"]

    assert ([key(r.to_dict()) for r in rows]
            == [key(json.loads(l)) for l in serial.stdout.splitlines()])


def test_sweep_with_a_failing_case_finishes_the_others(tmp_path):
    missions = _sweep_missions(tmp_path)
    bad = yaml.safe_load(Path(missions[0]).read_text())
    bad["nlp"] = {"nodes": 40, "max_iter": 2}            # this mission's NLP cannot converge
    Path(missions[0]).write_text(yaml.safe_dump(bad))
    res = CliRunner().invoke(cli, ["sweep", *missions, "-p", "1", "-o", str(tmp_path / "o"),
                                   "--json", "-q"])
    assert res.exit_code == 3
    rows = [json.loads(l) for l in res.stdout.splitlines()]
    by = {(r["mission"], str(r["p"])): r for r in rows}
    assert by[("m-survey", "nlp")]["status"] == "not_converged"
    assert "skipped" in by[("m-survey", "1")]["message"]
    assert by[("m-paper", "1")]["status"] == "optimal"


def test_sweep_rejects_bad_input_before_solving(tmp_path):
    res = CliRunner().invoke(cli, ["sweep", str(tmp_path / "missing.yaml"), "-o",
                                   str(tmp_path / "o")])
    assert res.exit_code == 2 and not (tmp_path / "o").exists()
    res = CliRunner().invoke(cli, ["sweep", "-p", "0-3", "-o", str(tmp_path / "o")])
    assert res.exit_code == 2


def test_sweep_on_a_local_dask_cluster(sweeps):
    distributed = pytest.importorskip("distributed")
    tmp, missions, serial, _ = sweeps
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        res = CliRunner().invoke(cli, ["sweep", *missions, "-p", "1-2", "-o",
                                       str(tmp / "d"), "--scheduler",
                                       cluster.scheduler_address, "--json", "-q"])
    assert res.exit_code == 0, res.stderr

    def key(r):
        return r["mission"], str(r["p"]), r["final_time"], r["status"]

    assert [key(json.loads(l)) for l in res.stdout.splitlines()] == \
        [key(json.loads(l)) for l in serial.stdout.splitlines()]
