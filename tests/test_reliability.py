"""Reliability: malformed input, impossible missions, forced failures, interruptions,
fuzzing. Nothing is lost, nothing unconverged is passed off as a solution.
"""
import json
import math
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from conftest import CONFIGS
from fields_data import bad_fields
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auvplan.cli import cli
from auvplan.config.errors import ConfigError
from auvplan.config.loader import load_mission, load_mission_text

DATA = Path(__file__).parent / "data"
BAD = DATA / "bad"
EXPECTED = [tuple(line.split("\t", 1)) for line in (BAD / "EXPECTED.tsv").read_text()
            .splitlines() if line and not line.startswith("#")]


def test_corpus_is_large_enough():
    assert len(EXPECTED) >= 25
    listed = {f for f, _ in EXPECTED}
    cases = {p.name for p in BAD.glob("*.yaml") if not p.name.endswith("_vehicle.yaml")}
    assert listed == cases


@pytest.fixture
def no_solve(monkeypatch):
    """Bad input must be refused before any solve: a solve that starts fails the test
    (instead of a wall-clock limit on the command).
    """
    from auvplan.methods.nlp.method import NlpMethod
    from auvplan.methods.stpp import method as stpp_method

    def refuse(*args, **kwargs):
        raise AssertionError("a solve started on input that should have been refused")

    monkeypatch.setattr(NlpMethod, "solve", refuse)
    monkeypatch.setattr(stpp_method, "solve_start", refuse)


@pytest.fixture
def corpus(tmp_path, monkeypatch, no_solve):
    work = tmp_path / "bad"
    shutil.copytree(BAD, work)
    bad_fields(work)   # the data sets the field cases read (tests/fields_data.py)
    monkeypatch.chdir(work)
    return work


@pytest.mark.parametrize("case,message", EXPECTED, ids=[c for c, _ in EXPECTED])
def test_malformed_input(corpus, case, message):
    before = sorted(p.name for p in corpus.iterdir())
    res = CliRunner().invoke(cli, ["nlp", case])
    assert res.exit_code == 2
    assert res.stderr.splitlines() == [message]
    assert "Traceback" not in res.output
    assert sorted(p.name for p in corpus.iterdir()) == before


def test_ten_megabyte_file_is_refused(tmp_path, monkeypatch, no_solve):
    monkeypatch.chdir(tmp_path)
    Path("big.yaml").write_text("vehicle: paper-auv\nfinal_state: {x: 5}\n" + "#" * 10_000_000)
    res = CliRunner().invoke(cli, ["stpp", "big.yaml", "-p", "2"])
    assert res.exit_code == 2
    assert res.stderr.splitlines() == [
        f"auvplan: big.yaml: file is {Path('big.yaml').stat().st_size} bytes, larger than the "
        "1000000 accepted"]
    assert sorted(os.listdir()) == ["big.yaml"]


@pytest.mark.parametrize("args,fragment", [
    (["stpp", "--switches", "0"], "must be at least 1, not 0"),
    (["stpp", "--switches", "-1"], "must be at least 1, not -1"),
    (["stpp", "--switches", "a"], "must be switch counts separated by commas, not 'a'"),
    (["stpp", "--switches", "100"], "must be at most 50, not 100"),
    (["nlp", "--nodes", "1"], "must be at least 2, not 1"),
    (["nlp", "--refine", "100,50"], "grid sizes must increase"),
    (["nlp", "--refine", "1,50"], "must be at least 2, not 1"),
    (["nlp", "--solver", "snopt"], "must be one of casadi, casadi-map, ipopt"),
    (["nlp", "--starts", "line,tilt"], "must be one of line, tilt+++, tilt+-+, tilt++0, "
                                       "not 'tilt'"),
    (["stpp", "-p", "2", "--ramp", "-1"], "must not be negative"),
    (["sweep", "--switches", "3-1"], "must be like 1-6"),
])
def test_bad_options(tmp_path, monkeypatch, no_solve, args, fragment):
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 2
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("auvplan: ") and fragment in lines[0]
    assert os.listdir() == []


def test_no_traceback_from_the_real_executable(tmp_path):
    for case in ("syntax_error.yaml", "negative_mass.yaml", "python_tag.yaml"):
        proc = subprocess.run([sys.executable, "-m", "auvplan", "stpp", str(BAD / case),
                               "-p", "3"], cwd=tmp_path, capture_output=True, text=True)
        assert proc.returncode == 2
        assert len(proc.stderr.splitlines()) == 1 and "Traceback" not in proc.stderr
        assert proc.stdout == ""
    assert os.listdir(tmp_path) == []


def test_impossible_mission_is_reported_infeasible(tmp_path):
    out = tmp_path / "r.h5"
    res = CliRunner().invoke(cli, ["nlp", str(DATA / "cannot_dive.yaml"), "-o", str(out),
                                   "-q"])
    assert res.exit_code == 3
    assert "status infeasible" in res.stdout
    assert "dynamics (Heun defects) could not be met" in res.stdout
    _assert_marked_unconverged(out, "infeasible")


def _assert_marked_unconverged(path, status):
    with h5py.File(path) as fh:
        assert fh.attrs["status"] == status and not fh.attrs["converged"]
        assert math.isnan(fh.attrs["final_time"])
        assert "trajectory" not in fh and "arcs" not in fh
        assert "last_iterate" in fh and "not a solution" in fh["last_iterate"].attrs["warning"]


def test_forced_failures_are_never_results(tmp_path, monkeypatch):
    runner = CliRunner()
    # Ipopt stopped by its iteration limit (the wall-clock limit is the same stop:
    # Maximum_CpuTime_Exceeded / Maximum_WallTime_Exceeded map to not_converged too)
    capped = tmp_path / "capped.yaml"
    capped.write_text("vehicle: paper-auv\nfinal_state: {x: 5, y: 3}\n"
                      "nlp: {nodes: 60, max_iter: 3, start_max_iter: 3}\n")
    out = tmp_path / "limit.h5"
    res = runner.invoke(cli, ["nlp", str(capped), "--time-limit", "600", "-o", str(out),
                              "-q"])
    assert res.exit_code == 3
    _assert_marked_unconverged(out, "not_converged")
    with h5py.File(out) as fh:   # --time-limit reaches Ipopt as its max_wall_time
        assert json.loads(fh["nlp/ipopt_options"][()])["max_wall_time"] == 600.0
    # STPP stopped by max_iter
    mission = tmp_path / "m.yaml"
    mission.write_text("vehicle: paper-auv\nfinal_state: {x: 5, y: 3}\n"
                       "stpp: {max_iter: 1, starts: 2, warm_nodes: 40}\n")
    out = tmp_path / "stpp.h5"
    res = runner.invoke(cli, ["stpp", str(mission), "-p", "2", "-o", str(out), "-q",
                              "--json"])
    assert res.exit_code == 3
    assert '"final_time": null' in res.stdout
    _assert_marked_unconverged(out, "not_converged")
    # an invalid number in the dynamics: every cold start evaluates NaN at one node
    # (at exactly theta = pi/2 the model still gives finite floats, tan = 1.6e16)
    import dataclasses

    import auvplan.methods.nlp.cold as method

    starts = method.default_starts

    def singular(problem, N, T0):
        out = []
        for start in starts(problem, N, T0):
            chi = start.state.copy()
            chi[len(chi) // 2, 4] = np.nan
            out.append(dataclasses.replace(start, state=chi))
        return out

    monkeypatch.setattr(method, "default_starts", singular)
    out = tmp_path / "nan.h5"
    res = runner.invoke(cli, ["nlp", "--nodes", "30", "-o", str(out), "-q"])
    assert res.exit_code == 3
    with h5py.File(out) as fh:
        assert fh["nlp/levels"][0]["ipopt_status"] == b"Invalid_Number_Detected"
    _assert_marked_unconverged(out, "error")


def test_stpp_start_outside_the_domain_is_an_answer_not_a_crash():
    from auvplan.config.loader import StppSettings
    from auvplan.methods.stpp.method import StartTask, auv_system, solve_start
    from auvplan.methods.stpp.warmstart import StppStart
    from auvplan.model.problem import Problem

    problem = Problem.from_mission(load_mission())
    rec = solve_start(StartTask(auv_system(problem), problem, 0, StppSettings(max_iter=20),
                                0.0),
                      StppStart("pitched", np.array([30.0]), np.array([[0, 0, 0, 0, 5.0, 0]])))
    assert rec.status in ("error", "not_converged", "infeasible")


WRITER = """
import os, pickle, signal, sys
import h5py
from auvplan.numerics import interrupt
from auvplan.outputs.hdf5 import write_result
interrupt.install()
res = pickle.load(open(sys.argv[1], "rb"))
sig, at, keep = int(sys.argv[3]), int(sys.argv[4]), sys.argv[5] == "keep"
if keep:
    write_result(sys.argv[2], res)   # a complete earlier file, to be kept
calls = [0]
create = h5py.Group.create_dataset
def signalling(self, *args, **kw):   # the signal arrives at the at-th dataset
    calls[0] += 1
    if calls[0] == at:
        os.kill(os.getpid(), sig)
    return create(self, *args, **kw)
h5py.Group.create_dataset = signalling
try:
    write_result(sys.argv[2], res)
except interrupt.Interrupted as exc:
    print(calls[0], flush=True)
    sys.exit(exc.exit_code)
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("keep", ["none", "keep"])
def test_signals_during_the_write_leave_no_partial_or_temporary_file(tmp_path, monkeypatch,
                                                                    sig, keep):
    """The signal is raised inside the write, at its first, a middle and its last
    dataset (the writer sends it to itself from h5py's create_dataset, so where it
    lands does not depend on timing): the writer exits 128 + signal, no temporary is
    left, and the target is either absent or the complete earlier file.
    """
    from conftest import pickled_large_copy

    from auvplan.config.loader import with_overrides
    from auvplan.methods.nlp.method import solve_nlp
    from auvplan.outputs.hdf5 import read_result

    mission = load_mission()
    pkl = tmp_path / "r.pkl"
    res = pickled_large_copy(solve_nlp(mission, with_overrides(mission.nlp, refine=(30,))),
                             10, pkl)
    from auvplan.outputs.hdf5 import write_result

    counted = []
    original = h5py.Group.create_dataset

    def counting(self, *args, **kw):   # how many datasets one write creates
        counted.append(1)
        return original(self, *args, **kw)

    with monkeypatch.context() as m:
        m.setattr(h5py.Group, "create_dataset", counting)
        write_result(tmp_path / "probe.h5", res)
    datasets = len(counted)
    assert datasets >= 10
    for at in (1, datasets // 2, datasets):
        target = tmp_path / f"out-{at}" / "r.h5"
        proc = subprocess.run([sys.executable, "-c", WRITER, str(pkl), str(target),
                               str(int(sig)), str(at), keep], capture_output=True, text=True,
                              timeout=120)
        assert proc.returncode == 128 + sig, proc.stderr
        assert int(proc.stdout) == at                  # it was inside the write
        names = sorted(p.name for p in target.parent.iterdir())
        if keep == "keep":
            assert names == ["r.h5"]                   # the earlier file, no temporary
            np.testing.assert_array_equal(read_result(target).state, res.state)
        else:
            assert names == []                         # nothing, no temporary


VALID = [p.read_text() for p in sorted(CONFIGS.glob("*mission*.yaml"))] + \
    [(CONFIGS / "survey_dive_turn.yaml").read_text()]


def _mutate(text, data):
    ops = data.draw(st.lists(st.tuples(st.sampled_from(["delete", "insert", "replace"]),
                                       st.integers(0, max(len(text) - 1, 0)),
                                       st.text(alphabet=":-[]{}#&*!|>'\"\t\n 0123456789.eE"
                                               "abcxyz", min_size=1, max_size=4)),
                             max_size=6))
    for op, i, s in ops:
        if op == "delete":
            text = text[:i] + text[i + len(s):]
        elif op == "insert":
            text = text[:i] + s + text[i:]
        else:
            text = text[:i] + s + text[i + len(s):]
    return text


@settings(derandomize=True, max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzzed_configs_raise_only_config_errors(data):
    base = data.draw(st.sampled_from(VALID))
    text = _mutate(base.replace("vehicle: paper_auv.yaml", "vehicle: paper-auv")
                   .replace("vehicle: survey_auv.yaml", "vehicle: paper-auv"), data)
    try:
        load_mission_text(text, "fuzz.yaml")
    except ConfigError as exc:
        assert "\n" not in str(exc)


yaml_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4)
    | st.dictionaries(st.sampled_from(["vehicle", "final_state", "initial_state", "x",
                                       "mass", "nlp", "stpp", "nodes", "theta", "name",
                                       "inertia"]) | st.text(max_size=5), children,
                      max_size=5), max_leaves=25)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(doc=yaml_values)
def test_random_yaml_documents_raise_only_config_errors(doc):
    try:
        text = yaml.safe_dump(doc)
    except Exception:
        return
    try:
        load_mission_text(text, "random.yaml")
    except ConfigError as exc:
        assert "\n" not in str(exc)
