"""Kernels compiled once per model structure (docs/model.md section 2c;
auvplan/numerics/kernels.py):
the vehicle's numbers and the current are parameters of the generated code, the
library cache is keyed by the structure alone and cannot hurt (a truncated or foreign
library is rebuilt, two processes compiling at once leave one good library, a cache
that cannot be written is said once and planned without).
"""
import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import CONFIGS

from auvplan.config.loader import load_mission, load_vehicle
from auvplan.model.problem import Problem
from auvplan.model.vehicle import VehicleModel
from auvplan.numerics import kernels


def _survey(tmp_path, current=None, **coefficients):
    """The survey dive-turn (configs/survey_dive_turn.yaml) with vehicle coefficients
    changed and a current, written to tmp_path.
    """
    vehicle = yaml.safe_load((CONFIGS / "survey_auv.yaml").read_text())
    vehicle.update(coefficients)
    folder = tmp_path / f"v{len(list(tmp_path.glob('v*')))}"
    folder.mkdir()
    (folder / "vehicle.yaml").write_text(yaml.safe_dump(vehicle))
    mission = yaml.safe_load((CONFIGS / "survey_dive_turn.yaml").read_text())
    mission["vehicle"] = "vehicle.yaml"
    if current is not None:
        mission["current"] = current
    (folder / "mission.yaml").write_text(yaml.safe_dump(mission))
    return load_mission(folder / "mission.yaml")


def _heun_defect(model, chi, tau, chi1, h):
    """Heun's defect (docs/model.md section 5) with the numpy evaluator of the model."""
    k1 = model.rhs_array(chi, tau)
    k2 = model.rhs_array(chi + h * k1, tau)
    return chi1 - chi - 0.5 * h * (k1 + k2)


def test_edited_coefficients_and_currents_keep_the_structure(tmp_path):
    """One coefficient edited (X_uu -801 for -800), or a current of 0.11 for 0.10 m/s:
    the same structure, other parameters; still water is its own structure.
    """
    base = _survey(tmp_path, current={"x": 0.1, "y": -0.05})
    quad = yaml.safe_load((CONFIGS / "survey_auv.yaml").read_text())["damping_quadratic"]
    edited = _survey(tmp_path, current={"x": 0.1, "y": -0.05},
                     damping_quadratic=[quad[0] - 1.0] + quad[1:])
    faster = _survey(tmp_path, current={"x": 0.11, "y": -0.05})
    along = _survey(tmp_path, current={"x": 0.1})
    still = _survey(tmp_path)
    models = [VehicleModel(m.vehicle, m.current) for m in (base, edited, faster, along, still)]
    assert len({m.structure for m in models[:4]}) == 1
    assert models[4].structure != models[0].structure
    assert len({tuple(m.parameters) for m in models}) == 5
    # theta holds the numbers: the changed one, and nothing else moves
    changed = np.flatnonzero(models[1].parameters != models[0].parameters)
    assert models[0].parameters[changed].tolist() == [quad[0]]


def test_the_parametric_model_is_the_model():
    """parametric(theta) with the numbers themselves evaluates as the model does (to
    the bit: the same operations), for every shipped vehicle, with and without a
    current and a thruster lag.
    """
    rng = np.random.default_rng(4)
    for path in sorted(CONFIGS.glob("*.yaml")):
        if "vehicle" in yaml.safe_load(path.read_text()):
            continue
        vehicle = load_vehicle(path)
        for current in (None, [0.2, -0.1, 0.05]):
            for lag in (None, 0.15):
                v = vehicle if lag is None else dataclasses.replace(
                    vehicle, time_constant=np.full(len(vehicle.thrust_min), lag))
                model = VehicleModel(v, current)
                chi = rng.normal(scale=0.3, size=model.nx)
                tau = rng.normal(size=model.n_controls)
                same = model.parametric(model.parameters)
                np.testing.assert_array_equal(
                    np.array(same.rhs(chi.tolist(), tau.tolist())),
                    np.array(model.rhs(chi.tolist(), tau.tolist())))


def test_one_compiled_step_serves_another_vehicle_and_current(tmp_path, monkeypatch):
    """The NLP step's kernels, read and compiled for one vehicle in one current, give
    another vehicle's numbers in another current exactly as its own numpy model does
    (Heun's defect, 1e-12 of its size), without compiling or reading the step again.
    """
    from auvplan.methods.nlp import mapped

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(kernels, "_LIBS", {})
    monkeypatch.setattr(mapped, "_KERNELS", {})
    a = Problem.from_mission(_survey(tmp_path, current={"x": 0.1, "y": -0.05}))
    quad = yaml.safe_load((CONFIGS / "survey_auv.yaml").read_text())["damping_quadratic"]
    b = Problem.from_mission(_survey(tmp_path, current={"x": -0.3, "y": 0.2, "z": 0.05},
                                     damping_quadratic=[2 * q for q in quad]))
    first = mapped.step_model(a)
    libraries = sorted((tmp_path / "cache").rglob("*.so"))
    builds = []
    monkeypatch.setattr(kernels, "_compile", lambda *a, **k: builds.append(a))
    monkeypatch.setattr(kernels, "_LIBS", {})   # a new process: only the disk is kept
    second = mapped.step_model(b)
    assert second.kernels is first.kernels and not builds
    assert sorted((tmp_path / "cache").rglob("*.so")) == libraries
    rng = np.random.default_rng(8)
    nx = 12
    chi, chi1 = rng.normal(scale=0.2, size=(2, nx))
    tau = rng.uniform(b.tau_min, b.tau_max)
    T, inv_N = 7.3, 0.05
    z = np.concatenate([chi, tau, chi1, [T, inv_N]])[None, :]
    out = np.empty((1, nx))
    second.grids["g"](out, np.ascontiguousarray(z))
    ref = _heun_defect(b.model, chi, tau, chi1, T * inv_N)
    np.testing.assert_allclose(out[0], ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    # and the first problem's own numbers still give its own defect
    first.grids["g"](out, np.ascontiguousarray(z))
    ref_a = _heun_defect(a.model, chi, tau, chi1, T * inv_N)
    np.testing.assert_allclose(out[0], ref_a, rtol=0, atol=1e-12 * np.abs(ref_a).max())


def test_the_arc_kernels_take_the_vehicle_as_data(tmp_path, monkeypatch):
    """STPP's arc integrator, compiled for one vehicle, integrates a vehicle with other
    numbers (twice the damping, another current) as SciPy's DOP853 does on that
    vehicle's numpy model (the state within 1e-9), with no compilation.
    """
    from scipy.integrate import solve_ivp

    from auvplan.methods.stpp.method import auv_system

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(kernels, "_LIBS", {})
    a = Problem.from_mission(_survey(tmp_path, current={"x": 0.1, "y": -0.05}))
    quad = yaml.safe_load((CONFIGS / "survey_auv.yaml").read_text())["damping_quadratic"]
    b = Problem.from_mission(_survey(tmp_path, current={"x": -0.2, "y": 0.1},
                                     damping_quadratic=[2 * q for q in quad]))
    auv_system(a)
    builds = []
    monkeypatch.setattr(kernels, "_compile", lambda *a, **k: builds.append(a))
    monkeypatch.setattr(kernels, "_LIBS", {})
    system = auv_system(b)
    assert not builds
    u = 0.6 * b.tau_max
    y0 = np.concatenate([b.chi0, np.eye(12).ravel(), np.zeros(12 * len(u))])
    run = system.integrate_arc(u, y0, 4.0, 1e-11, 1e-12)
    ref = solve_ivp(lambda t, x: b.model.rhs_array(x, u), (0, 4.0), b.chi0,
                    method="DOP853", rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(run.y[:12], ref.y[:, -1], rtol=0, atol=1e-9)


PROBE = """
import sys
import casadi as ca
import numpy as np
from auvplan.numerics import kernels
x = ca.SX.sym("x", 3)
name = sys.argv[1] if len(sys.argv) > 1 else "probe_kernel"
fn = ca.Function(name, [x], [ca.vertcat(ca.sin(x[0]), x[1] * x[2], 2 * x[0])])
point = np.array([0.3, -1.2, 2.5])
call = kernels.fast_function(fn)
ok = isinstance(call, kernels._CompiledFunction) and np.allclose(
    call(point), fn(point).full().ravel(), rtol=1e-15, atol=0)
print(int(ok))
"""


def test_a_truncated_or_foreign_library_is_rebuilt(tmp_path):
    """A library cut short, emptied, or another kernel's library at its name (a copy,
    another build's leftover) is found out by its stamp before it is loaded: a new
    process rebuilds it and gets the CasADi function's numbers, and never crashes;
    another version of auvplan or CasADi compiles into a file of its own.
    """
    if kernels._compiler() is None:
        pytest.skip("no C compiler")
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))

    def probe(*args):
        run = subprocess.run([sys.executable, "-c", PROBE, *args], env=env, text=True,
                             capture_output=True, timeout=300)
        assert run.returncode == 0, run.stderr
        return run.stdout.strip()

    assert probe() == "1" and probe("other_kernel") == "1"
    lib, = (tmp_path / "cache").rglob("probe_kernel_*.so")
    foreign, = (tmp_path / "cache").rglob("other_kernel_*.so")
    whole = lib.read_bytes()
    for damage in (whole[: len(whole) // 2], whole[:-1], whole[:100], foreign.read_bytes(),
                   b""):
        lib.write_bytes(damage)
        assert probe() == "1"
        assert lib.read_bytes() != damage and lib.stat().st_size > 100
    assert not list((tmp_path / "cache").rglob("*.tmp"))


def test_another_version_compiles_into_another_file(tmp_path, monkeypatch):
    """The library's name holds the versions of auvplan and CasADi and the compiler's
    flags (kernels._build_tag): another version never loads this one's file.
    """
    import casadi as ca

    if kernels._compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    x = ca.SX.sym("x", 2)
    fn = ca.Function("versioned_kernel", [x], [x[0] * x[1]])
    for tag in ("", " other"):
        monkeypatch.setattr(kernels, "_LIBS", {})
        monkeypatch.setattr(kernels, "_build_tag",
                            lambda cc, opt, t=tag, f=kernels._build_tag: f(cc, opt) + t)
        assert kernels.fast_function(fn)(np.array([2.0, 3.0]))[0] == 6.0
    assert len(list((tmp_path / "cache").rglob("versioned_kernel_*.so"))) == 2


CONCURRENT = """
import sys
import casadi as ca
import numpy as np
from auvplan.numerics import kernels
built = []
compile_ = kernels._compile
kernels._compile = lambda *a, **k: (built.append(1), compile_(*a, **k))[1]
x = ca.SX.sym("x", 4)
f = ca.Function("race_kernel", [x], [ca.vertcat(*[ca.cos(x[i]) * x[(i + 1) % 4]
                                                 for i in range(4)])])
sys.stdin.readline()   # both processes start compiling when the test says so
call = kernels.fast_function(f)
p = np.array([0.1, 0.2, 0.3, 0.4])
ok = isinstance(call, kernels._CompiledFunction) and np.allclose(call(p), f(p).full().ravel())
print(int(ok), len(built))
"""


def test_two_processes_compiling_one_kernel_leave_one_good_library(tmp_path):
    """Two processes compile the same kernel into an empty cache at once (a sweep's
    workers, two users' jobs): both compile it, both get its numbers, and the cache
    holds one library and no partial file.
    """
    if kernels._compiler() is None:
        pytest.skip("no C compiler")
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    procs = [subprocess.Popen([sys.executable, "-c", CONCURRENT], env=env, text=True,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE)
             for _ in range(2)]
    for p in procs:   # both wait on their input: released together
        p.stdin.write("\n")
        p.stdin.flush()
    outs = [p.communicate(timeout=300)[0].split() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert [o[0] for o in outs] == ["1", "1"]
    libs = list((tmp_path / "cache").rglob("race_kernel_*"))
    assert len(libs) == 1 and libs[0].suffix == ".so"
    again = subprocess.run([sys.executable, "-c", CONCURRENT], env=env, text=True,
                           input="\n", capture_output=True, check=True)
    assert again.stdout.split() == ["1", "0"]    # the one library is used as it is


def test_a_cache_that_cannot_be_written_is_said_once_and_planned_without(tmp_path):
    """XDG_CACHE_HOME on a file (no folder can be made there): the kernels are compiled
    for this run only, one line on stderr says so, and the NLP plans as it does with a
    cache (the same T); nothing is left in the temporary folder.
    """
    if kernels._compiler() is None:
        pytest.skip("no C compiler")
    blocked = tmp_path / "not-a-folder"
    blocked.write_text("")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "plan.h5"
    env = dict(os.environ, XDG_CACHE_HOME=str(blocked), TMPDIR=str(tmp))
    run = subprocess.run([sys.executable, "-m", "auvplan", "nlp", "--refine", "30", "-o",
                          str(out), "-q"], env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    notes = [line for line in run.stderr.splitlines() if "kernel cache" in line]
    assert len(notes) == 1 and "cannot be written" in notes[0] and "\n" not in notes[0]
    assert out.exists() and not list(tmp.iterdir())
    cached = subprocess.run([sys.executable, "-m", "auvplan", "nlp", "--refine", "30", "-q",
                             "-o", str(tmp_path / "again.h5")], capture_output=True,
                            text=True, env=dict(os.environ,
                                                XDG_CACHE_HOME=str(tmp_path / "c")))
    assert cached.returncode == 0
    assert run.stdout.split()[2] == cached.stdout.split()[2]   # "T = 12.xxxxxx s"


def test_a_kernel_that_cannot_be_compiled_is_said_once_and_evaluated_by_casadi(tmp_path):
    """A compiler that fails (here one that always exits 1): one line on stderr says
    which kernel and why, every kernel is then CasADi's own evaluation with its
    numbers, and the cache holds no library and no partial file.
    """
    cc = tmp_path / "failing-cc"
    cc.write_text("#!/bin/sh\necho 'cc1: internal compiler error' >&2\nexit 1\n")
    cc.chmod(0o755)
    code = ("import casadi as ca, numpy as np\n"
            "from auvplan.numerics import kernels\n"
            "x = ca.SX.sym('x', 2)\n"
            "for k in range(3):\n"
            "    f = ca.Function(f'failing_{k}', [x], [x * (k + 1)])\n"
            "    call = kernels.fast_function(f)\n"
            "    assert isinstance(call, kernels._Fallback)\n"
            "    assert np.array_equal(call(np.array([1.0, 2.0])), [k + 1, 2 * k + 2])\n")
    env = dict(os.environ, CC=str(cc), XDG_CACHE_HOME=str(tmp_path / "cache"))
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "could not be compiled (failing_0" in lines[0]
    assert "exited with 1" in lines[0]
    assert not list((tmp_path / "cache").rglob("*.so"))
    assert not list((tmp_path / "cache").rglob("*.tmp"))
