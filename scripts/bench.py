"""Benchmark: auvplan's NLP chain against the obvious alternative, CasADi's Opti stack.

    python scripts/bench.py [--quick] [--json bench.json] [--solver casadi-map]
    python scripts/bench.py --kernels [--all-configs]
    python scripts/bench.py --fields

Each side runs in its own process (so that peak RSS is its own), on the paper mission,
with the same Heun NLP, the same refinement schedule and the same Ipopt tolerances
(tol 1e-8, mu_strategy adaptive):

- auvplan: ``solve_nlp`` from the built-in mission to the HDF5 file (YAML to HDF5);
- peers: the same transcription written directly in CasADi ``Opti`` (``expand=True``,
  ``mu_strategy adaptive``) from the cold start T0 = 15.3 s, each level warm-started
  by interpolating the previous one, twice: primal and dual like auvplan (the fair
  peer: ``opti.set_initial(opti.lam_g, ...)`` and auvplan's warm-start options), and
  primal only (what ``set_initial`` on the variables alone gives).

Then, in the same run: auvplan's chain extended to 4 N (N = 16 000), plain and with the
smoothing term (the chain users run, docs/model.md section 5), Ipopt's own timing
statistics (per iteration, per Hessian and Jacobian call, linear algebra, function
evaluations) of chains ending at the last two N and at 4 N, ``auvplan sweep`` of the
paper mission over p = 1..6 as a user runs it, and STPP_p for p = 1..6 from auvplan's
NLP result, one solve after another and each alone, and each alone from the NLP that
``auvplan stpp`` solves without ``--from``. ``--quick`` uses the schedule
50,100,200 and p = 1..2. A baseline level that exceeds ``--peer-limit`` seconds of Ipopt
is stopped by Ipopt's ``max_wall_time`` and reported as such.
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np


def rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_auvplan(refine, solver, out, ipopt=None, plain=True):
    """auvplan's chain on the paper mission: ``plain`` the Heun NLP with objective T (no
    smoothing term), the problem the peers solve; else with the smoothing term of the
    settings, the chain users run.
    """
    from auvplan.config.loader import load_mission, with_overrides
    from auvplan.methods.nlp.method import solve_nlp
    from auvplan.outputs.hdf5 import write_nlp

    t0 = time.perf_counter()
    mission = load_mission()
    settings = with_overrides(mission.nlp, refine=refine, solver=solver)
    if plain:
        settings = with_overrides(settings, smoothing=0.0)
    if ipopt:
        settings = with_overrides(settings, ipopt=dict(settings.ipopt, **ipopt))
    result = solve_nlp(mission, settings)
    write_nlp(out, result)
    wall = time.perf_counter() - t0
    return {"wall": wall, "T": result.final_time, "status": result.status,
            "peak_rss_mb": rss_mb(),
            "levels": [{"N": lv.nodes, "iterations": lv.iterations,
                        "iterations_all_starts": lv.iterations_total, "status": lv.status,
                        "T": lv.final_time, "times": lv.times} for lv in result.levels]}


#: auvplan's warm-start options (auvplan.solvers.ipopt.WARM_START_OPTIONS), for the fair peer.
def _warm_options():
    from auvplan.solvers.ipopt import WARM_START_OPTIONS

    return dict(WARM_START_OPTIONS)


def run_opti(refine, limit, dual=False):
    """The Opti peer. ``dual``: warm-start every level primal *and* dual like auvplan
    (defect multipliers sampled at the new midpoints, thrust-bound multipliers scaled by
    N_old / N_new, the boundary and T multipliers carried over, and auvplan's
    ``warm_start_init_point`` options); otherwise primal only.
    """
    import casadi as ca

    from auvplan.config.loader import load_mission
    from auvplan.model.problem import Problem

    t_all = time.perf_counter()
    problem = Problem.from_mission(load_mission())
    F = problem.model.casadi_rhs(parametric=False)
    levels, prev = [], None
    for N in refine:
        t0 = time.perf_counter()
        opti = ca.Opti()
        X = opti.variable(12, N + 1)
        U = opti.variable(6, N)
        T = opti.variable()
        h = T / N
        # constraint groups in lam_g order: defects (12 per interval), chi_0, chi_N,
        # thrust bounds (N per component), T >= T_min
        for k in range(N):
            k1 = F(X[:, k], U[:, k])
            k2 = F(X[:, k] + h * k1, U[:, k])
            opti.subject_to(X[:, k + 1] == X[:, k] + h / 2 * (k1 + k2))
        opti.subject_to(X[:, 0] == problem.chi0)
        opti.subject_to(X[:, N] == problem.chiT)
        for j in range(6):
            opti.subject_to(opti.bounded(problem.tau_min[j], U[j, :], problem.tau_max[j]))
        opti.subject_to(T >= 1e-3)
        opti.minimize(T)
        s = np.linspace(0, 1, N + 1)
        if prev is None:
            T0 = 15.3
            chi = problem.chi0[:, None] + s[None, :] * (problem.chiT - problem.chi0)[:, None]
            tau = np.zeros((6, N))
        else:
            T0, chi_p, tau_p, lam_p = prev
            N_old = tau_p.shape[1]
            s_old = np.linspace(0, 1, chi_p.shape[1])
            chi = np.vstack([np.interp(s, s_old, chi_p[i]) for i in range(12)])
            mid = (np.arange(N) + 0.5) / N
            idx = np.minimum((mid * N_old).astype(int), N_old - 1)
            tau = tau_p[:, idx]
        opti.set_initial(X, chi)
        opti.set_initial(U, tau)
        opti.set_initial(T, T0)
        options = {"tol": 1e-8, "mu_strategy": "adaptive", "print_level": 0, "sb": "yes",
                   "max_wall_time": float(limit)}
        if dual and prev is not None:
            defect = lam_p[: 12 * N_old].reshape(N_old, 12)[idx].ravel()
            ends = lam_p[12 * N_old: 12 * N_old + 24]
            bounds = lam_p[12 * N_old + 24: 12 * N_old + 24 + 6 * N_old].reshape(6, N_old)
            bounds = (bounds[:, idx] * (N_old / N)).ravel()
            opti.set_initial(opti.lam_g, np.concatenate([defect, ends, bounds,
                                                         lam_p[-1:]]))
            options.update(_warm_options())
        opti.solver("ipopt", {"expand": True, "print_time": False}, options)
        build = time.perf_counter() - t0
        t1 = time.perf_counter()
        try:
            sol = opti.solve()
            stats = sol.stats()
            val = sol.value
        except RuntimeError:
            stats = opti.stats()
            val = opti.debug.value
        total = time.perf_counter() - t1
        ipopt = float(stats.get("t_wall_total", total))  # inside Ipopt; the rest is set-up
        prev = (float(val(T)), np.array(val(X)), np.array(val(U)),
                np.array(val(opti.lam_g)).ravel())
        levels.append({"N": N, "iterations": int(stats.get("iter_count", -1)),
                       "status": stats.get("return_status", "?"), "T": prev[0],
                       "times": {"build": build, "setup": total - ipopt, "ipopt": ipopt,
                                 "total": build + total}})
        if stats.get("return_status") not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            break
    return {"wall": time.perf_counter() - t_all, "T": prev[0], "peak_rss_mb": rss_mb(),
            "status": levels[-1]["status"], "levels": levels}


_STATS = {"iterations": r"Number of Iterations\.+:\s*(\d+)",
          "jacobian_calls": r"Number of equality constraint Jacobian evaluations\s*=\s*(\d+)",
          "hessian_calls": r"Number of Lagrangian Hessian evaluations\s*=\s*(\d+)",
          "ipopt_wall": r"OverallAlgorithm\.+:.*wall:\s*([\d.]+)",
          "linear_algebra": r"PDSystemSolverSolveOnce\.+:.*wall:\s*([\d.]+)",
          "function_evaluations": r"Function Evaluations\.+:.*wall:\s*([\d.]+)",
          "jacobian": r"Equality constraint Jacobian\.+:.*wall:\s*([\d.]+)",
          "hessian": r"Lagrangian Hessian\.+:.*wall:\s*([\d.]+)"}


def run_ipopt_stats(schedule, solver):
    """Ipopt's own timing statistics of the last level of a chain ending at N."""
    import re

    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, "ipopt.out")
        run_auvplan(schedule, solver, os.path.join(tmp, "r.h5"),
                    ipopt={"print_timing_statistics": "yes", "output_file": log,
                           "file_print_level": 3})
        text = open(log).read()  # the last solve writes it last
    out = {"N": schedule[-1]}
    for key, pattern in _STATS.items():
        found = re.findall(pattern, text)
        out[key] = float(found[-1]) if found else float("nan")
    return out


def run_sweep(max_p):
    """``auvplan sweep`` of the paper mission over p = 1..max_p, as a user runs it."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, "-m", "auvplan", "sweep", "--switches",
                              f"1-{max_p}", "-o", tmp, "--json", "-q"],
                             capture_output=True, text=True)
        wall = time.perf_counter() - t0
    rows = [json.loads(line) for line in res.stdout.splitlines() if line.startswith("{")]
    return {"wall": wall, "exit_code": res.returncode,
            "rows": [{"p": r["p"], "T": r["final_time"], "status": r["status"],
                      "time": r["time_s"]} for r in rows]}


def _timed_stpp(mission, p, nlp, previous=None):
    """One ``solve_stpp`` of STPP_p, timed: (result, its row of the tables)."""
    from auvplan.config.loader import with_overrides
    from auvplan.methods.stpp.method import solve_stpp

    t0 = time.perf_counter()
    res = solve_stpp(mission, with_overrides(mission.stpp, switches=p), nlp=nlp,
                     previous=previous)
    return res, {"p": p, "T": res.final_time, "status": res.status,
                 "time": time.perf_counter() - t0, "starts": len(res.starts),
                 "converged": res.starts_converged, "terminal_error": res.terminal_error,
                 "slowest_start": max(s.wall_time for s in res.starts)}


def run_stpp(nlp_file, max_p):
    """STPP_p, p = 1..max_p, from the N = 4000 result: one solve after another (STPP_{p-1}
    one more start, as in a sweep without the shared queue) and each alone (what
    ``auvplan stpp --from NLP.h5 --switches P`` does).
    """
    from auvplan.config.loader import load_mission
    from auvplan.outputs.hdf5 import read_nlp

    mission = load_mission()
    nlp = read_nlp(nlp_file)
    rows, prev = [], None
    for p in range(1, max_p + 1):
        prev, row = _timed_stpp(mission, p, nlp, previous=prev)
        _, alone = _timed_stpp(mission, p, nlp)
        row.update(T_alone=alone["T"], status_alone=alone["status"],
                   time_alone=alone["time"], slowest_start=alone["slowest_start"])
        rows.append(row)
    return {"rows": rows}


def run_stpp_default(max_p):
    """STPP_p, p = 1..max_p, each alone from the NLP that ``auvplan stpp MISSION -p P``
    solves without ``--from`` (the automatic NLP's first stable grid), solved once.
    """
    from auvplan.config.loader import load_mission
    from auvplan.methods.nlp.method import solve_nlp

    mission = load_mission()
    t0 = time.perf_counter()
    nlp = solve_nlp(mission, mission.nlp, first_level_only=True)
    return {"nlp_time": time.perf_counter() - t0, "nlp_nodes": len(nlp.time) - 1,
            "nlp_T": nlp.final_time,
            "rows": [_timed_stpp(mission, p, nlp)[1] for p in range(1, max_p + 1)]}


def run_flights(samples=200):
    """The paper mission's STPP_3 (from the default command's NLP): the LQR along it,
    then ``samples`` vehicles (spread 0.2) flown closed loop and open loop, each in one
    batched integration (auvplan.analysis.montecarlo.fly_batch), timed apart.
    """
    from auvplan.analysis.montecarlo import Perturbation, fly_batch, sample, summarise
    from auvplan.analysis.tracking import lqr
    from auvplan.config.loader import load_mission, with_overrides
    from auvplan.methods.nlp.method import solve_nlp
    from auvplan.methods.stpp.method import solve_stpp

    mission = load_mission()
    nlp = solve_nlp(mission, mission.nlp, first_level_only=True)
    plan = solve_stpp(mission, with_overrides(mission.stpp, switches=3), nlp=nlp)
    drawn = sample(mission, samples, Perturbation(0.2))
    t0 = time.perf_counter()
    tracker = lqr(plan)
    t_lqr = time.perf_counter() - t0
    out = {"samples": samples, "T": plan.final_time, "lqr": t_lqr}
    for mode, trk in (("closed_loop", tracker), ("open_loop", None)):
        t0 = time.perf_counter()
        raw = fly_batch(plan, drawn, trk)
        out[mode] = {"time": time.perf_counter() - t0,
                     "position": summarise(raw["position"])}
    return out


def child(args):
    """Run one side and print its JSON (used through subprocesses)."""
    refine = tuple(int(n) for n in args.refine.split(","))
    if args.child == "auvplan":
        out = run_auvplan(refine, args.solver, args.out)
    elif args.child == "chain-long":
        out = run_auvplan(refine + (4 * refine[-1],), args.solver, args.out)
    elif args.child == "chain-long-smooth":
        out = run_auvplan(refine + (4 * refine[-1],), args.solver, args.out, plain=False)
    elif args.child == "stats":
        out = [run_ipopt_stats(tuple(n for n in refine if n < N) + (N,), args.solver)
               for N in (refine[-2], refine[-1], 4 * refine[-1])]
    elif args.child == "sweep":
        out = run_sweep(args.max_p)
    elif args.child == "opti":
        out = run_opti(refine, args.peer_limit)
    elif args.child == "opti-dual":
        out = run_opti(refine, args.peer_limit, dual=True)
    elif args.child == "stpp-default":
        out = run_stpp_default(args.max_p)
    elif args.child == "flights":
        out = run_flights()
    else:
        out = run_stpp(args.out, args.max_p)
    print(json.dumps(out))


def spawn(kind, args, out):
    cmd = [sys.executable, __file__, "--child", kind, "--refine", args.refine,
           "--solver", args.solver, "--out", out, "--peer-limit", str(args.peer_limit),
           "--max-p", str(args.max_p)]
    res = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def _timed(cmd, env):
    """Wall seconds of one command and its first line of output."""
    t0 = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if res.returncode:
        raise RuntimeError(f"{' '.join(cmd)}: exit {res.returncode}: {res.stderr.strip()}")
    return wall, res.stdout.strip().splitlines()[0]


def _survey_variant(folder, name, current, quadratic_surge=None):
    """configs/survey_dive_turn.yaml in ``current``, its vehicle's X_uu optionally
    changed, written to ``folder``; returns the mission's path.
    """
    import yaml

    root = os.path.join(os.path.dirname(__file__), "..", "configs")
    with open(os.path.join(root, "survey_auv.yaml")) as fh:
        vehicle = yaml.safe_load(fh)
    if quadratic_surge is not None:
        vehicle["damping_quadratic"][0] = quadratic_surge
    with open(os.path.join(root, "survey_dive_turn.yaml")) as fh:
        mission = yaml.safe_load(fh)
    mission.update(vehicle=f"{name}-vehicle.yaml", current=current)
    for suffix, data in (("-vehicle.yaml", vehicle), (".yaml", mission)):
        with open(os.path.join(folder, name + suffix), "w") as fh:
            yaml.safe_dump(data, fh)
    return os.path.join(folder, name + ".yaml")


def kernel_figures(all_configs: bool = False) -> str:
    """Issue 40's figures, side by side in one run from an empty kernel cache: a new
    structure's first `auvplan nlp` (compile included), the same command again, and
    the first command of new numbers (a coefficient, a current) in a cached structure;
    with ``all_configs``, the cache's size after every mission of configs/.
    """
    import glob

    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, XDG_CACHE_HOME=os.path.join(tmp, "cache"))
        cmd = [sys.executable, "-m", "auvplan", "nlp", "-q", "-o", os.path.join(tmp, "o.h5")]
        base = _survey_variant(tmp, "dive-current", {"x": 0.1, "y": -0.05})
        edited = _survey_variant(tmp, "dive-xuu", {"x": 0.1, "y": -0.05}, -80.1)
        faster = _survey_variant(tmp, "dive-faster", {"x": 0.11, "y": -0.05})
        rows = []
        for label, mission in (("survey dive-turn in a current, new structure", base),
                               ("the same command again", base),
                               ("X_uu -80.1 instead of -80 (new numbers)", edited),
                               ("the current 0.11 instead of 0.10 m/s (new numbers)", faster),
                               ("the paper mission, new structure", None),
                               ("the paper mission again", None)):
            wall, line = _timed(cmd + ([mission] if mission else []), env)
            rows.append((label, wall, line))
        lines = ["| `auvplan nlp` from an empty kernel cache | wall (s) | result |",
                 "|---|---|---|"]
        lines += [f"| {label} | {wall:.2f} | {line.split(' -> ')[0]} |"
                  for label, wall, line in rows]
        lines.append(f"\nNew numbers against the same command again: "
                     f"{rows[2][1] / rows[1][1]:.2f}x (X_uu), {rows[3][1] / rows[1][1]:.2f}x "
                     f"(current)")
        if all_configs:
            from auvplan.config.loader import load_mission
            from auvplan.model.problem import Problem

            root = os.path.join(os.path.dirname(__file__), "..", "configs")
            missions = sorted(glob.glob(os.path.join(root, "*.yaml"))
                              + glob.glob(os.path.join(root, "suite", "*.yaml")))
            structures = set()
            for path in missions:
                try:
                    mission = load_mission(path)
                except Exception:   # a vehicle file
                    continue
                structures.add(Problem.from_mission(mission).model.structure)
                out = os.path.join(tmp, "c.h5")
                subprocess.run([sys.executable, "-m", "auvplan", "nlp", path, "-q", "-o", out],
                               env=env, capture_output=True)
                subprocess.run([sys.executable, "-m", "auvplan", "stpp", path, "-p", "2",
                                "--from", out, "-q", "-o", os.path.join(tmp, "s.h5")],
                               env=env, capture_output=True)
            libraries = glob.glob(os.path.join(tmp, "cache", "auvplan", "kernels", "*.so"))
            lines.append(f"\nAfter `auvplan nlp` and `auvplan stpp -p 2` of every mission of "
                         f"configs/ ({len(missions)} files): {len(libraries)} libraries for "
                         f"{len(structures)} structures (and the three above)")
    return "\n".join(lines)


def field_figures(repeats: int = 3) -> str:
    """Issue 42's figures, side by side in one run, kernels compiled first (each
    command run once before the timing): the paper mission's transfer in a current
    of (0.1, 0.05) m/s given as the constant ``current`` and as a data set with that
    velocity everywhere (the same mission, the same T), and the eddy crossing
    (configs/eddy_crossing.yaml); then a second forecast of the eddy (its velocities
    scaled by 1.2, another file) planned from a kernel cache that holds the first:
    the libraries in the cache before and after (a new forecast compiles nothing).
    """
    import glob

    import xarray as xr
    import yaml

    root = os.path.join(os.path.dirname(__file__), "..", "configs")
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, XDG_CACHE_HOME=os.path.join(tmp, "cache"))
        x, y = np.linspace(-40.0, 60.0, 11), np.linspace(-40.0, 40.0, 9)
        xr.Dataset({"uo": (("x", "y"), np.full((11, 9), 0.05)),
                    "vo": (("x", "y"), np.full((11, 9), 0.1))},
                   coords={"x": x, "y": y}).to_netcdf(os.path.join(tmp, "uniform.nc"),
                                                      engine="h5netcdf")
        ds = xr.open_dataset(os.path.join(root, "fields", "eddy.nc")).load()
        (ds * 1.2).assign_attrs(ds.attrs).to_netcdf(os.path.join(tmp, "eddy2.nc"),
                                                    engine="h5netcdf")
        missions = {}
        for name, current in (("constant", {"x": 0.1, "y": 0.05}),
                              ("data set", {"file": "uniform.nc"})):
            for length, target in (("", {"x": 5, "y": 3}), ("-40m", {"x": 40, "z": 1})):
                path = os.path.join(tmp, f"{name.replace(' ', '-')}{length}.yaml")
                with open(path, "w") as fh:
                    yaml.safe_dump({"vehicle": "paper-auv", "name": "c",
                                    "initial_state": {"z": 1} if length else {},
                                    "final_state": target, "current": current}, fh)
                missions[name + length] = path
        eddy = os.path.join(root, "eddy_crossing.yaml")
        with open(eddy) as fh:
            spec = yaml.safe_load(fh)
        spec.update(vehicle=os.path.join(root, spec["vehicle"]),
                    current={"file": os.path.join(tmp, "eddy2.nc")})
        eddy2 = os.path.join(tmp, "eddy2.yaml")
        with open(eddy2, "w") as fh:
            yaml.safe_dump(spec, fh)
        cmd = [sys.executable, "-m", "auvplan", "nlp", "-q", "-o", os.path.join(tmp, "o.h5")]
        cases = [("paper, constant current", missions["constant"]),
                 ("paper, the same current as a data set", missions["data set"]),
                 ("40 m ahead, constant current", missions["constant-40m"]),
                 ("40 m ahead, the same current as a data set", missions["data set-40m"]),
                 ("eddy crossing", eddy)]
        for _, path in cases:     # compile
            _timed(cmd + [path], env)
        walls = {label: [] for label, _ in cases}
        lines_out = {}
        for _ in range(repeats):  # interleaved
            for label, path in cases:
                wall, line = _timed(cmd + [path], env)
                walls[label].append(wall)
                lines_out[label] = line
        before = len(glob.glob(os.path.join(tmp, "cache", "auvplan", "kernels", "*.so")))
        wall2, line2 = _timed(cmd + [eddy2], env)
        after = len(glob.glob(os.path.join(tmp, "cache", "auvplan", "kernels", "*.so")))
    med = {k: float(np.median(v)) for k, v in walls.items()}
    lines = [f"| `auvplan nlp -q`, kernels compiled | median wall of {repeats} (s) | result |",
             "|---|---|---|"]
    lines += [f"| {k} | {med[k]:.2f} | {lines_out[k].split(' -> ')[0]} |" for k in med]
    lines.append(f"| a second eddy forecast (x 1.2), first run | {wall2:.2f} | "
                 f"{line2.split(' -> ')[0]} |")
    ratio = med["paper, the same current as a data set"] / med["paper, constant current"]
    ratio40 = (med["40 m ahead, the same current as a data set"]
               / med["40 m ahead, constant current"])
    lines.append(f"\nThe data set against the constant current: {ratio:.2f}x (paper), "
                 f"{ratio40:.2f}x (40 m). Kernel libraries before the second forecast "
                 f"{before}, after {after}.")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--kernels", action="store_true",
                    help="only the compiled kernels' figures (issue 40), from an empty cache")
    ap.add_argument("--fields", action="store_true",
                    help="gridded currents against a constant one (issue 42's figures)")
    ap.add_argument("--all-configs", action="store_true",
                    help="with --kernels: also the cache's size after every config")
    ap.add_argument("--json")
    ap.add_argument("--solver", default="casadi-map")
    ap.add_argument("--refine")
    ap.add_argument("--peer-limit", type=float, default=600.0)
    ap.add_argument("--max-p", type=int)
    ap.add_argument("--child")
    ap.add_argument("--out")
    args = ap.parse_args()
    if args.refine is None:
        args.refine = "50,100,200" if args.quick else "100,400,1000,4000"
    if args.max_p is None:
        args.max_p = 2 if args.quick else 6
    if args.child:
        return child(args)
    if args.kernels:
        print(kernel_figures(args.all_configs))
        return None
    if args.fields:
        print(field_figures())
        return None
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "nlp.h5")
        ours = spawn("auvplan", args, out)
        long_chain = spawn("chain-long", args, os.path.join(tmp, "long.h5"))
        long_smooth = spawn("chain-long-smooth", args, os.path.join(tmp, "smooth.h5"))
        stats = spawn("stats", args, out)
        sweep = spawn("sweep", args, out)
        fair = spawn("opti-dual", args, out)
        peer = spawn("opti", args, out)
        stpp = spawn("stpp", args, out)
        stpp_default = spawn("stpp-default", args, out)
        flights = spawn("flights", args, out)
    stages = ("build", "nl_write", "import", "setup", "ipopt", "load", "total")
    lines = [f"Machine: {os.cpu_count()} cores; schedule {args.refine}; auvplan solver "
             f"{args.solver}", "",
             "| side | N | status | T (s) | iterations | " + " | ".join(stages) + " |",
             "|---" * (5 + len(stages)) + "|"]
    for name, side in (("auvplan", ours), ("CasADi Opti, primal-dual warm start", fair),
                       ("CasADi Opti, primal warm start", peer)):
        for lv in side["levels"]:
            lines.append(f"| {name} | {lv['N']} | {lv['status']} | {lv['T']:.6f} | "
                         f"{lv['iterations']} | " + " | ".join(
                             f"{lv['times'].get(s, 0.0):.1f}" for s in stages) + " |")
    lines += ["", "| side | total wall (s) | peak RSS (MB) | final T (s) |", "|---|---|---|---|",
              f"| auvplan (YAML to HDF5) | {ours['wall']:.1f} | {ours['peak_rss_mb']:.0f} | "
              f"{ours['T']:.6f} |",
              f"| CasADi Opti, primal-dual warm start | {fair['wall']:.1f} | "
              f"{fair['peak_rss_mb']:.0f} | {fair['T']:.6f} |",
              f"| CasADi Opti, primal warm start | {peer['wall']:.1f} | "
              f"{peer['peak_rss_mb']:.0f} | {peer['T']:.6f} |",
              "", f"Speed-up: {fair['wall'] / ours['wall']:.1f}x against the fair peer, "
              f"{peer['wall'] / ours['wall']:.1f}x against the primal-only one", "",
              "| p | T (s) | status | time per solve (s) | starts converged | terminal error "
              "| alone: T (s) | alone: time (s) | alone: slowest start (s) |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in stpp["rows"]:
        lines.append(f"| {r['p']} | {r['T']:.6f} | {r['status']} | {r['time']:.1f} | "
                     f"{r['converged']}/{r['starts']} | {r['terminal_error']:.1e} | "
                     f"{r['T_alone']:.6f} | {r['time_alone']:.1f} | "
                     f"{r['slowest_start']:.1f} |")
    lines += ["", "STPP_p as `auvplan stpp MISSION -p P` solves it without `--from`: the NLP "
              f"on its first stable grid (N = {stpp_default['nlp_nodes']}, T = "
              f"{stpp_default['nlp_T']:.6f} s, {stpp_default['nlp_time']:.1f} s, solved "
              "once), then each p alone", "",
              "| p | T (s) | status | time per solve (s) | starts converged | slowest start (s) |",
              "|---|---|---|---|---|---|"]
    for r in stpp_default["rows"]:
        lines.append(f"| {r['p']} | {r['T']:.6f} | {r['status']} | {r['time']:.1f} | "
                     f"{r['converged']}/{r['starts']} | {r['slowest_start']:.1f} |")
    lines += ["", f"auvplan, the chain extended to N = {long_chain['levels'][-1]['N']}: "
              f"{long_chain['wall']:.1f} s, {long_chain['peak_rss_mb']:.0f} MB peak, "
              f"T = {long_chain['T']:.6f} ({long_chain['status']}); with the smoothing "
              f"term (the chain users run): {long_smooth['wall']:.1f} s "
              f"({long_smooth['wall'] / long_chain['wall']:.2f} x), T = "
              f"{long_smooth['T']:.6f} ({long_smooth['status']}); last level "
              f"{long_chain['levels'][-1]['iterations']} against "
              f"{long_smooth['levels'][-1]['iterations']} iterations, "
              f"{long_chain['levels'][-1]['times'].get('ipopt', 0):.1f} against "
              f"{long_smooth['levels'][-1]['times'].get('ipopt', 0):.1f} s", "",
              "| N | iterations | Ipopt wall (s) | per iteration (ms) | Hessian per call (ms) "
              "| Jacobian per call (ms) | linear algebra (s) | function evaluations |",
              "|---|---|---|---|---|---|---|---|"]
    for st in stats:
        lines.append(
            f"| {st['N']} | {st['iterations']:.0f} | {st['ipopt_wall']:.2f} | "
            f"{1e3 * st['ipopt_wall'] / st['iterations']:.0f} | "
            f"{1e3 * st['hessian'] / st['hessian_calls']:.1f} | "
            f"{1e3 * st['jacobian'] / st['jacobian_calls']:.1f} | "
            f"{st['linear_algebra']:.2f} | {st['function_evaluations']:.2f} s, "
            f"{100 * st['function_evaluations'] / st['ipopt_wall']:.0f} % |")
    lines += ["", f"Flying the paper mission's STPP_3 (T = {flights['T']:.6f} s) on "
              f"{flights['samples']} vehicles, spread 0.2: LQR {flights['lqr']:.1f} s; "
              f"closed loop {flights['closed_loop']['time']:.1f} s (median miss "
              f"{flights['closed_loop']['position']['median']:.2e} m), open loop "
              f"{flights['open_loop']['time']:.1f} s (median miss "
              f"{flights['open_loop']['position']['median']:.2e} m)"]
    lines += ["", f"`auvplan sweep` of the paper mission, p = 1..{args.max_p}: "
              f"{sweep['wall']:.1f} s (exit {sweep['exit_code']}); per case: " + ", ".join(
                  f"{r['p']} {r['time']:.1f} s" for r in sweep["rows"])]
    print("\n".join(lines))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"auvplan": ours, "chain_long": long_chain,
                       "chain_long_smooth": long_smooth, "ipopt_stats": stats,
                       "sweep": sweep, "opti_dual": fair, "opti": peer, "stpp": stpp,
                       "stpp_default": stpp_default, "flights": flights,
                       "speedup_fair": fair["wall"] / ours["wall"],
                       "speedup": peer["wall"] / ours["wall"]}, fh, indent=1)


if __name__ == "__main__":
    main()
