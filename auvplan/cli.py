"""The ``auvplan`` command line: a thin Click layer over the library.

Commands parse their options, call the library and map its exceptions to exit codes
(docs/cli.md, "Exit codes and failure policy"): 0 success, 1 internal error, 2 bad input, 3
not converged,
130/143 interrupted. Errors are one line on stderr; ``--debug`` shows the traceback.
"""
from __future__ import annotations

import dataclasses
import json
import sys
import traceback

import click
import numpy as np
from click.core import ParameterSource

from auvplan import __version__
from auvplan.config.errors import (
    EXIT_INTERNAL,
    EXIT_NOT_CONVERGED,
    EXIT_OK,
    AuvplanError,
    ConfigError,
)
from auvplan.methods.result import CONVERGED
from auvplan.numerics import interrupt

REPORT_URL = "the auvplan issue tracker"


class _Group(click.Group):
    """Click group that turns every failure into one line on stderr and an exit code."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True,
             **extra):
        argv = list(sys.argv[1:] if args is None else args)
        debug = "--debug" in argv
        previous = interrupt.install()
        try:
            rv = super().main(argv, prog_name, complete_var, standalone_mode=False, **extra)
        except click.UsageError as exc:
            cmd = f" {exc.ctx.command.name}" if exc.ctx and exc.ctx.parent else ""
            _fail(f"usage{cmd}: {exc.format_message()}", exc.exit_code)
        except click.ClickException as exc:
            _fail(exc.format_message(), exc.exit_code)
        except interrupt.Interrupted as exc:
            _fail(f"interrupted ({exc}); no result file was left behind", exc.exit_code)
        except (KeyboardInterrupt, click.exceptions.Abort):
            _fail("interrupted (SIGINT); no result file was left behind", 130)
        except AuvplanError as exc:
            if debug:
                traceback.print_exc()
            _fail(str(exc), exc.exit_code)
        except Exception as exc:  # a bug: say so, and where to report it
            signalled = interrupt.pending_error()
            if signalled is not None:  # a signal raised inside a C extension comes out
                _fail(f"interrupted ({signalled}); no result file was left behind",
                      signalled.exit_code)  # wrapped (e.g. SystemError): still a signal
            if debug:
                traceback.print_exc()
            where = traceback.extract_tb(exc.__traceback__)[-1]
            _fail(f"internal error: {type(exc).__name__}: {exc} (at "
                  f"{where.filename.rsplit('/', 1)[-1]}:{where.lineno}; please report it "
                  f"to {REPORT_URL}, with the --debug output)", EXIT_INTERNAL)
        finally:
            interrupt.restore(previous)
        sys.exit(rv if isinstance(rv, int) else 0)


def _fail(message: str, code: int):
    click.echo(f"auvplan: {' '.join(message.split())}", err=True)
    sys.exit(code)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="auvplan")
@click.option("--debug", is_flag=True, help="Show tracebacks of errors.")
@click.pass_context
def cli(ctx, debug):
    """Time-optimal trajectories for autonomous underwater vehicles.

    MISSION is a mission YAML file or a built-in mission name; it defaults to the
    built-in reference mission of Chyba & Haberkorn ("paper").
    """
    ctx.obj = {"debug": debug}


def _positive_int(minimum, maximum=None):
    def convert(ctx, param, value):
        if value is None:
            return None
        if value < minimum:
            raise click.BadParameter(f"must be at least {minimum}, not {value}")
        if maximum is not None and value > maximum:
            raise click.BadParameter(f"must be at most {maximum}, not {value}")
        return value

    return convert


class _Setting(click.Option):
    """An option that sets a declared key (``setting="nlp.nodes"``): its value is checked
    by the declaration in :mod:`auvplan.config.settings`, and its help shows the declared range.
    The declaration is read only when the option is given or its help shown, so that
    ``auvplan --help`` does not import pydantic.
    """

    def __init__(self, *args, setting: str, parse=None, **kw):
        self.setting, self.parse = tuple(setting.split(".")), parse
        super().__init__(*args, **kw)

    def process_value(self, ctx, value):
        value = super().process_value(ctx, value)
        given = ctx.get_parameter_source(self.name) not in (None, ParameterSource.DEFAULT)
        if not given or value is None:   # not on the command line: nothing to check
            return value
        from auvplan.config.settings import check_value

        try:
            if self.parse is not None:
                value = self.parse(value)
            check_value(*self.setting, value)
        except ValueError as exc:
            raise click.BadParameter(str(exc), ctx=ctx, param=self) from None
        return value

    def get_help_record(self, ctx):
        from auvplan.config.settings import range_text

        record = super().get_help_record(ctx)
        allowed = range_text(*self.setting)
        return (record[0], f"{record[1]} [{allowed}]") if record and allowed else record


def _int_list(value: str, what: str) -> tuple:
    try:
        return tuple(int(v) for v in value.split(","))
    except ValueError:
        raise ValueError(f"must be {what} separated by commas, not {value!r}") from None


def _grid_list(value: str) -> tuple:
    return _int_list(value, "grid sizes")


def _name_list(value: str) -> tuple:
    return tuple(v.strip() for v in value.split(","))


class _Progress:
    """Progress on stderr: one line per stage; Ipopt iterations as one updating line
    when stderr is a terminal. Nothing of it goes to stdout.
    """

    def __init__(self):
        self.tty = sys.stderr.isatty()
        self.open_line = False

    def __call__(self, msg):
        self._end_line()
        click.echo(f"auvplan: {msg}", err=True)

    def iteration(self, label, it, objective, infeasibility):
        if not self.tty:
            return
        click.echo(f"\rauvplan: {label}: iteration {it:4d}  objective {objective:.6f}  "
                   f"infeasibility {infeasibility:.1e}   ", err=True, nl=False)
        self.open_line = True

    def _end_line(self):
        if self.open_line:
            click.echo("", err=True)
            self.open_line = False


def _progress(quiet):
    return None if quiet else _Progress()


def _emit(payload: dict, as_json: bool, line: str):
    if as_json:
        click.echo(json.dumps(payload, sort_keys=True))
    else:
        click.echo(line)


@cli.command()
@click.argument("mission", required=False)
@click.option("--nodes", type=int, cls=_Setting, setting="nlp.nodes",
              help="Grid size N of a single solve.")
@click.option("--refine", cls=_Setting, setting="nlp.refine", parse=_grid_list,
              metavar="N1,N2,...", help="Refinement schedule, e.g. 100,400,1000,4000.")
@click.option("--solver", cls=_Setting, setting="nlp.solver", help="Ipopt backend.")
@click.option("--starts", cls=_Setting, setting="nlp.starts", parse=_name_list,
              metavar="NAME,...", help="Cold starts to solve on the first grid (default: "
                                      "all).")
@click.option("--time-limit", type=float, cls=_Setting, setting="nlp.time_limit",
              help="Wall-clock limit per Ipopt solve, s.")
@click.option("--from", "from_plan", type=click.Path(dir_okay=False),
              help="A plan of this mission (STPP or NLP result) to start from.")
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="Result file (default: <mission>-nlp.h5).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--quiet", "-q", is_flag=True, help="No progress on stderr.")
def nlp(mission, from_plan, output, as_json, quiet, nodes, refine, **overrides):
    """Solve the discretised time-optimal NLP (Heun's scheme) with Ipopt.

    Without --nodes or --refine the grids are chosen from the vehicle (stable for
    Heun's scheme) and refined until T and the flown control have converged.
    """
    from auvplan.config.loader import with_overrides
    from auvplan.methods.nlp.method import NlpMethod
    from auvplan.model.problem import Problem
    from auvplan.outputs.hdf5 import read_result, write_nlp

    if nodes is not None and refine is not None:
        raise click.UsageError("give either --nodes or --refine, not both")
    plan = read_result(from_plan) if from_plan else None
    mission_ = _mission_and_source(mission, plan, from_plan)
    # the options of the nlp section (--solver, --starts, --time-limit) in ``overrides``
    settings = with_overrides(mission_.nlp, refine=(nodes,) if nodes else refine,
                              **overrides)
    out = output or f"{mission_.name}-nlp.h5"
    problem = Problem.from_mission(mission_)
    result = NlpMethod(plan=plan).solve(problem, settings, progress=_progress(quiet))
    if quiet:  # warnings reach stderr even without progress
        for w in result.warnings:
            click.echo(f"auvplan: warning: {w}", err=True)
    write_nlp(out, result)
    payload = {"method": "nlp", "final_time": result.final_time if result.converged else None,
               "status": result.status, "output": str(out), "nodes": result.nodes,
               "levels": [lv.nodes for lv in result.levels],
               "iterations": [lv.iterations for lv in result.levels],
               "start": result.start, "warnings": result.warnings,
               "wall_time": round(result.wall_time, 3), "mission": mission_.name}
    _emit(payload, as_json, f"{result.message} -> {out}")
    return EXIT_OK if result.converged else EXIT_NOT_CONVERGED


@cli.command()
@click.argument("mission", required=False)
@click.option("--switches", "-p", cls=_Setting, setting="stpp.leg_switches",
              parse=lambda v: _int_list(v, "switch counts"),
              help="Number p of switching times (p + 1 arcs) of every leg, or one per "
                   "leg of a mission with waypoints: 2,3,2 [1 to 50 each].")
@click.option("--from", "from_nlp", type=click.Path(dir_okay=False),
              help="NLP result whose switching structure seeds the starts.")
@click.option("--starts", type=int, cls=_Setting, setting="stpp.starts",
              help="Number of deterministic starts.")
@click.option("--ramp", type=float, cls=_Setting, setting="stpp.ramp",
              help="Duration of linear thrust ramps at junctions, s.")
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="Result file (default: <mission>-stpp<P>.h5).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--quiet", "-q", is_flag=True, help="No progress on stderr.")
def stpp(mission, switches, from_nlp, starts, ramp, output, as_json, quiet):
    """Solve STPP_p, the switching-time parameterisation: p switching times, constant
    thrust on each arc, arcs integrated with DOP853.
    """
    from auvplan.config.loader import with_overrides
    from auvplan.methods.stpp.method import StppMethod, switches_of
    from auvplan.model.legs import leg_switches
    from auvplan.model.problem import Problem
    from auvplan.outputs.hdf5 import read_nlp, write_stpp

    nlp_result = read_nlp(from_nlp) if from_nlp else None
    mission_ = _mission_and_source(mission, nlp_result, from_nlp)
    one = switches is not None and len(switches) == 1
    settings = with_overrides(mission_.stpp, switches=switches[0] if one else None,
                              leg_switches=None if one else switches, starts=starts,
                              ramp=ramp)
    if one and settings.leg_switches:  # the command line's one p for every leg
        settings = settings.model_copy(update={"leg_switches": None})
    p = switches_of(settings)
    problem = Problem.from_mission(mission_)
    leg_switches(problem, p)   # one count per leg
    tag = p if np.ndim(p) == 0 else "-".join(map(str, p))
    out = output or f"{mission_.name}-stpp{tag}.h5"
    result = StppMethod(nlp=nlp_result).solve(problem, settings, progress=_progress(quiet))
    write_stpp(out, result)
    payload = {"method": "stpp", "final_time": result.final_time if result.converged else None,
               "status": result.status, "output": str(out), "switches": result.switches,
               "terminal_error": result.terminal_error, "ramp": result.ramp,
               "starts": len(result.starts), "starts_converged": result.starts_converged,
               "nlp_final_time": (result.nlp_final_time
                                  if result.nlp_final_time == result.nlp_final_time else None),
               "wall_time": round(result.wall_time, 3), "mission": mission_.name}
    _emit(payload, as_json, f"{result.message} -> {out}")
    return EXIT_OK if result.converged else EXIT_NOT_CONVERGED


def _mission_and_source(mission, result, path):
    """The mission to solve: the MISSION argument, or with only ``--from`` the one stored
    in that result; a ``--from`` result must be of the same mission and converged.
    """
    from auvplan.config.loader import load_mission

    if result is not None and mission is None:
        mission_ = result.mission
    else:
        mission_ = load_mission(mission)
    if result is None:
        return mission_
    _check_same_problem(mission_, result, path)
    return dataclasses.replace(mission_, inputs=mission_.inputs + (str(path),))


def _check_same_problem(mission, nlp_result, path):
    """A result file given with --from must be of this mission, and converged."""
    stored = nlp_result.mission
    same = (stored.vehicle == mission.vehicle
            and np.array_equal(stored.initial_state, mission.initial_state)
            and np.array_equal(stored.final_state, mission.final_state)
            and len(stored.waypoints) == len(mission.waypoints)
            and all(u == v for u, v in zip(stored.waypoints, mission.waypoints)))
    if not same:
        raise ConfigError(f"was computed for another mission or vehicle "
                          f"('{stored.name}'), not for '{mission.name}'", file=str(path))
    if not nlp_result.converged:
        raise ConfigError(f"holds a {nlp_result.method.upper()} result that did not "
                          f"converge ({nlp_result.status})", file=str(path))


def _summary(path) -> dict:
    from auvplan.outputs.hdf5 import read_attrs, read_result

    result = read_result(path)
    attrs = read_attrs(path)
    out = {"file": str(path), "method": result.method, "status": result.status,
           "converged": result.converged, "mission": result.mission_name,
           "final_time": result.final_time if result.converged else None,
           "wall_time": attrs.get("wall_time"),
           "provenance": {k: attrs.get(k) for k in (
               "auvplan_version", "created", "host", "command", "ipopt_version",
               "inputs", "inputs_sha256") if k in attrs},
           "ocean": {k: attrs[k] for k in attrs if k.startswith(("current_", "seabed_"))
                     and k != "current_units" or k == "start_time"}}
    grid = {"N": "nodes", "p": "switches"}[result.leg_grid_label]
    if len(result.legs) > 1:
        out["legs"] = [{"start": leg.start, "duration": leg.duration, "miss": leg.miss,
                        grid: result.leg_grid(leg)} for leg in result.legs]
    out.update(result.summary())
    return out, result


@cli.command()
@click.argument("result", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
def show(result, as_json):
    """Summarise a result file: method, status, T, arcs, solver statistics, provenance."""
    info, res = _summary(result)
    if as_json:
        click.echo(json.dumps(info, sort_keys=True, default=str))
        return EXIT_OK
    T = f"{info['final_time']:.6f} s" if info["final_time"] is not None else "none (not converged)"
    lines = [f"{info['file']}: {info['method'].upper()} result for mission '{info['mission']}'",
             f"  status      {info['status']}", f"  final time  {T}"]
    lines.extend(res.report_lines())
    if len(res.legs) > 1:
        lines.append(f"  leg  start (s)  duration (s)  {res.leg_grid_label:>5}  miss at its end")
        for k, leg in enumerate(res.legs):
            lines.append(f"  {k + 1:<4} {leg.start:9.3f}  {leg.duration:12.3f}  "
                         f"{res.leg_grid(leg):>5}  {leg.miss:.1e}")
    ocean = info["ocean"]
    for name in ("current", "seabed"):
        if f"{name}_file" in ocean:
            lines.append(f"  {name:<11} {ocean[name + '_file']} (sha256 "
                         f"{str(ocean[name + '_sha256'])[:12]}), window "
                         f"{ocean[name + '_window']}")
    prov = info["provenance"]
    lines.append(f"  made by     auvplan {prov.get('auvplan_version')} on {prov.get('host')} "
                 f"at {prov.get('created')} (Ipopt {prov.get('ipopt_version')})")
    click.echo("\n".join(lines))
    return EXIT_OK


@cli.command()
@click.argument("result", type=click.Path(dir_okay=False))
@click.option("--tol", type=float, help="Accepted terminal error (default: 1e-6 for STPP, "
                                        "1e-2 for NLP).")
@click.option("--state-tol", type=float, help="Accepted violation of the mission's state "
                                              "limits on the dense re-flight (default: "
                                              "1e-3 for STPP, 1e-2 for NLP).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
def verify(result, tol, state_tol, as_json):
    """Re-fly the stored control with DOP853 and report the terminal error."""
    from auvplan.analysis.verify import DEFAULT_TOLERANCE, STATE_TOLERANCE
    from auvplan.analysis.verify import verify as _verify
    from auvplan.outputs.hdf5 import read_result

    res = read_result(result)
    if not res.converged:
        raise ConfigError(f"holds no solution to verify (status {res.status})", file=result)
    tol = DEFAULT_TOLERANCE[res.method] if tol is None else tol
    state_tol = STATE_TOLERANCE[res.method] if state_tol is None else state_tol
    v = _verify(res)
    ok_terminal = v.error <= tol
    ok_limits = v.state_violation <= state_tol
    ok = ok_terminal and ok_limits
    payload = {"file": result, "terminal_error": v.terminal_error,
               "position_error": v.position_error, "attitude_error": v.attitude_error,
               "tolerance": tol, "state_violation": v.state_violation,
               "state_violation_component": v.state_violation_component,
               "state_tolerance": state_tol, "ok": ok,
               "waypoint_miss": [float(e) for e in v.waypoint_miss]}
    line = (f"{result}: terminal error {v.terminal_error:.2e} (position "
            f"{v.position_error:.2e} m, attitude {v.attitude_error:.2e} rad)"
            + (f", waypoints missed by at most {max(v.waypoint_miss):.2e}"
               if len(v.waypoint_miss) else "")
            + f": {'within' if ok_terminal else 'NOT within'} {tol:g}")
    if v.state_violation > 0 or not ok_limits:
        line += (f"; state limits broken by {v.state_violation:.2e} "
                 f"({v.state_violation_component}): "
                 f"{'within' if ok_limits else 'NOT within'} {state_tol:g}")
    _emit(payload, as_json, line)
    return EXIT_OK if ok else EXIT_NOT_CONVERGED


@cli.command()
@click.argument("result", type=click.Path(dir_okay=False))
@click.option("--compare", multiple=True, type=click.Path(dir_okay=False),
              help="Further results to overlay.")
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="Figure file, .png/.pdf/.svg (default: RESULT with .png).")
@click.option("--pmp", is_flag=True, help="Switching functions over the controls (NLP).")
def plot(result, compare, output, pmp):
    """Plot states and thrust of a result (and others, overlaid)."""
    from pathlib import Path

    from auvplan.outputs.hdf5 import read_result
    from auvplan.outputs.plots import plot_results

    results = [read_result(p) for p in (result, *compare)]
    out = output or str(Path(result).with_suffix(".png"))
    if Path(out).suffix.lower() not in (".png", ".pdf", ".svg"):
        raise click.BadParameter("the figure must be .png, .pdf or .svg", param_hint="'-o'")
    if pmp:
        from auvplan.analysis.pmp import check
        from auvplan.outputs.plots import plot_pmp

        if not results[0].has_costate or not results[0].converged:
            raise ConfigError("--pmp needs a converged NLP result", file=result)
        plot_pmp(results[0], check(results[0]), out)
    else:
        plot_results(results, out)
        m0 = results[0].mission
        if m0 is not None and (m0.waypoints or m0.current_field is not None
                               or m0.seabed is not None or m0.keep_out):
            from auvplan.outputs.plots import plot_route

            route = str(Path(out).with_name(f"{Path(out).stem}-route{Path(out).suffix}"))
            plot_route(results, route)
            click.echo(route)
    click.echo(out)
    return EXIT_OK


@cli.command()
@click.argument("missions", nargs=-1)
@click.option("--switches", "-p", default="1-5", show_default=True,
              help="Switch counts: a range 1-6 or a list 1,3,5.")
@click.option("--jobs", "-j", type=int, default=1, callback=_positive_int(1),
              show_default=True, help="Missions solved in parallel (processes).")
@click.option("-o", "--output", "outdir", default="sweep", show_default=True,
              type=click.Path(file_okay=False), help="Directory of the result files.")
@click.option("--resume", is_flag=True, help="Reuse results made from the same inputs.")
@click.option("--scheduler", help="Dask scheduler address (needs auvplan[cluster]).")
@click.option("--json", "as_json", is_flag=True, help="One JSON line per case on stdout.")
@click.option("--quiet", "-q", is_flag=True, help="No progress on stderr.")
def sweep(missions, switches, jobs, outdir, resume, scheduler, as_json, quiet):
    """One NLP per mission, then STPP_p for each p; a file per case and a summary."""
    from auvplan.batch.sweep import format_table, parse_switches, run_sweep
    from auvplan.config.loader import load_mission
    from auvplan.config.settings import range_text

    try:
        ps = parse_switches(switches)
    except ValueError:
        raise click.BadParameter(f"must be like 1-6 or 1,3,5 ({range_text('stpp', 'switches')}), "
                                 f"not {switches!r}",
                                 param_hint="'--switches'") from None
    loaded = [load_mission(m) for m in (missions or (None,))]  # all input checked first
    names = [m.name for m in loaded]
    if len(set(names)) != len(names):
        raise ConfigError(f"two missions are named alike ({', '.join(names)}): their result "
                          "files would collide; give them distinct 'name:' keys")
    rows = run_sweep(loaded, ps, outdir, jobs=jobs, resume=resume, scheduler=scheduler,
                     progress=_progress(quiet))
    if as_json:
        for r in rows:
            click.echo(json.dumps({k: (None if v != v else v) for k, v in r.to_dict().items()},
                                  sort_keys=True))
    else:
        click.echo(format_table(rows))
        click.echo(f"summary: {outdir}/summary.csv, {outdir}/summary.png")
    ok = all(r.status in CONVERGED for r in rows)
    return EXIT_OK if ok else EXIT_NOT_CONVERGED


@cli.command()
@click.argument("mission", required=False)
@click.option("--points", type=int, default=8, show_default=True,
              callback=_positive_int(2), help="Points of the front (the first: minimum time).")
@click.option("--max-factor", type=float, default=2.0, show_default=True,
              help="The last point's final time over the minimum time.")
@click.option("-o", "--output", "outdir", default="pareto", show_default=True,
              type=click.Path(file_okay=False), help="Directory of the result files.")
@click.option("--quiet", "-q", is_flag=True, help="No progress on stderr.")
def pareto(mission, points, max_factor, outdir, quiet):
    """The time-energy front: minimum time, then minimum energy at fixed final times
    up to MAX_FACTOR times it; a file per point, summary.csv and pareto.png.
    """
    from auvplan.batch.pareto import front
    from auvplan.config.loader import load_mission

    if not max_factor > 1.0:
        raise click.BadParameter(f"must be above 1, not {max_factor:g}",
                                 param_hint="'--max-factor'")
    rows = front(load_mission(mission), points, max_factor, outdir,
                 progress=_progress(quiet))
    for r in rows:
        click.echo(f"point {r.point}: T = {r.final_time:.4f} s, E = "
                   f"{r.energy:.2f} J ({r.status}) -> {r.file}")
    click.echo(f"summary: {outdir}/summary.csv, {outdir}/pareto.png")
    ok = all(r.status in CONVERGED for r in rows)
    return EXIT_OK if ok else EXIT_NOT_CONVERGED


@cli.command(name="check")
@click.argument("result", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
def check_cmd(result, as_json):
    """Pontryagin check: costate, switching functions, Hamiltonian; written into the
    file under /pmp. NLP: costate from the defect multipliers; STPP: carried back from
    the terminal multipliers through the arcs' transition matrices.
    """
    from auvplan.analysis.pmp import check
    from auvplan.outputs.hdf5 import read_result, write_pmp

    res = read_result(result)
    if not res.converged:
        raise ConfigError(f"holds no solution to check (status {res.status})", file=result)
    try:
        report = check(res)
    except ValueError as exc:
        raise ConfigError(str(exc), file=result) from None
    write_pmp(result, report)
    info = {"file": result, **report.summary()}
    if as_json:
        click.echo(json.dumps(info, sort_keys=True))
        return EXIT_OK
    what = res.grid_text()
    lines = [f"{result}: Pontryagin check ({what})",
             f"  Hamiltonian  mean {report.hamiltonian_mean:.6f}, relative spread "
             f"{report.hamiltonian_spread:.2e} (constant along an extremal)",
             "  thrust  consistent  decisive  singular arcs (s)"]
    for name, frac in report.consistency.items():
        arcs = ", ".join(f"{a:.2f}-{b:.2f}" for a, b in report.singular_arcs[name]) or "-"
        lines.append(f"  {name:<6}  {frac:10.4f}  {report.decisive[name]:8.3f}  {arcs}")
    click.echo("\n".join(lines))
    return EXIT_OK


def _converged_plans(paths) -> list:
    from auvplan.outputs.hdf5 import read_result

    loaded = [read_result(p) for p in paths]
    for p, r in zip(paths, loaded):
        if not r.converged:
            raise ConfigError(f"holds no converged plan (status {r.status})", file=p)
    return loaded


@cli.command()
@click.argument("plan", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
def track(plan, as_json):
    """Compute the time-varying LQR that holds PLAN (its mission's tracking weights)
    and store its gains in the file under /tracking.
    """
    from auvplan.analysis.tracking import lqr
    from auvplan.outputs.hdf5 import write_tracking

    result = _converged_plans([plan])[0]
    tracker = lqr(result)
    write_tracking(plan, tracker)
    info = {"file": plan, "points": len(tracker.time), "gains_shape": list(tracker.gains.shape),
            "largest_gain": float(np.abs(tracker.gains).max())}
    _emit(info, as_json, f"{plan}: LQR gains on {len(tracker.time)} points, K(t) of shape "
                         f"{tracker.gains.shape[1]} x {tracker.gains.shape[2]} -> /tracking")
    return EXIT_OK


@cli.command()
@click.argument("plans", nargs=-1, required=True)
@click.option("--samples", "-k", type=int, default=200, show_default=True,
              callback=_positive_int(1), help="Number of sampled vehicles.")
@click.option("--spread", type=float, default=0.2, show_default=True,
              help="Relative half-width of the damping, added-mass and inertia factors.")
@click.option("--current-spread", type=float, default=0.0, show_default=True,
              help="Half-width of the current's error on each component, m/s.")
@click.option("--lag-spread", type=float, default=0.0, show_default=True,
              help="Relative half-width of the thruster lag's factor.")
@click.option("--current-ensemble", multiple=True, type=click.Path(dir_okay=True),
              help="A data set of a forecast ensemble (repeat it, or give F1,F2,...): "
                   "vehicle k flies in member k mod M.")
@click.option("--controller", type=click.Choice(["lqr", "none"]), default="lqr",
              show_default=True, help="The feedback flown beside the open loop.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--jobs", "-j", type=int, default=1, callback=_positive_int(1))
@click.option("--scheduler", help="Dask scheduler address (needs auvplan[cluster]).")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Figure file.")
@click.option("--json", "as_json", is_flag=True, help="One JSON line per plan on stdout.")
def fly(plans, samples, controller, output, as_json, **sampling):
    """Fly plans on sampled vehicles (coefficients, current and lag off the model),
    open loop and with the tracking feedback; the misses' median, p90 and p99.
    """
    from auvplan.analysis.montecarlo import Perturbation
    from auvplan.analysis.montecarlo import fly as fly_plans
    from auvplan.outputs.hdf5 import read_tracking
    from auvplan.outputs.plots import plot_flights

    # the sampling options: --spread, --current-spread, --lag-spread, --seed, --jobs,
    # --scheduler
    spread, current_spread = sampling["spread"], sampling["current_spread"]
    lag_spread, seed = sampling["lag_spread"], sampling["seed"]
    for name, value in (("--spread", spread), ("--lag-spread", lag_spread)):
        if not 0 <= value < 1:
            raise click.BadParameter("must be in [0, 1)", param_hint=f"'{name}'")
    if not current_spread >= 0:
        raise click.BadParameter("must not be negative", param_hint="'--current-spread'")
    loaded = _converged_plans(plans)
    for path, result in zip(plans, loaded):
        result.tracker = read_tracking(path) if controller == "lqr" else None
    ensemble = tuple(p for item in sampling["current_ensemble"] for p in item.split(",") if p)
    if ensemble and any(r.mission.current_field is None for r in loaded):
        raise ConfigError("--current-ensemble needs plans made in a gridded current "
                          "(mission key current.file)")
    how = Perturbation(spread, current_spread, lag_spread, seed, ensemble)
    try:
        rows = fly_plans(loaded, samples, how, controller, sampling["jobs"],
                         sampling["scheduler"])
    except ValueError as exc:
        if not str(exc).startswith("--current-ensemble"):
            raise
        raise ConfigError(str(exc)) from None
    if output:
        plot_flights(rows, output, how)
    legs = any(r.mission.waypoints for r in loaded)
    if as_json:
        for r in rows:
            click.echo(json.dumps(r.to_json(), sort_keys=True))
        return EXIT_OK
    click.echo(f"{samples} vehicles, spread {spread:g}, current +-{current_spread:g} m/s, "
               f"lag +-{lag_spread:g}, seed {seed}: terminal position miss (m), attitude "
               f"miss (rad), largest path deviation (m), time saturated"
               + (", largest waypoint miss (m)" if legs else ""))
    click.echo(f"{'plan':<12} {'mode':<12} {'T (s)':>8} {'pos med':>9} {'pos p99':>9} "
               f"{'att med':>9} {'att p99':>9} {'path p99':>9} {'sat med':>8}"
               + (f" {'wp p99':>9}" if legs else ""))
    for r in rows:
        for k, m in r.modes().items():
            click.echo(f"{r.plan:<12} {k.replace('_', ' '):<12} {r.final_time:8.3f} "
                       f"{m['position']['median']:9.2e} {m['position']['p99']:9.2e} "
                       f"{m['attitude']['median']:9.2e} {m['attitude']['p99']:9.2e} "
                       f"{m['path']['p99']:9.2e} {m['saturation']['median']:8.2f}"
                       + (f" {m['waypoint']['p99']:9.2e}" if legs else ""))
    return EXIT_OK


@cli.command()
@click.argument("plan", type=click.Path(dir_okay=False))
@click.option("--rate", type=float, required=True, help="Control rate, Hz.")
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="Schedule CSV (default: <plan>-schedule.csv).")
def export(plan, rate, output):
    """Write PLAN as the schedule a vessel's controller runs: one CSV row per control
    period (the command held to the next row, the reference state); the gains as a
    second file where the plan is tracked (docs/format.md, "Schedule").
    """
    from pathlib import Path

    from auvplan.outputs.hdf5 import read_tracking
    from auvplan.outputs.schedule import write_schedule

    if not rate > 0:
        raise click.BadParameter("must be positive", param_hint="'--rate'")
    result = _converged_plans([plan])[0]
    out = output or str(Path(plan).with_suffix("")) + "-schedule.csv"
    paths = write_schedule(out, result, rate, read_tracking(plan))
    click.echo(" ".join(str(p) for p in paths))
    return EXIT_OK


@cli.command()
@click.argument("mission", required=False)
def validate(mission):
    """Load and validate a mission (and its vehicle), then print it resolved."""
    from auvplan.config.loader import load_mission

    click.echo(load_mission(mission).to_yaml(), nl=False)


@cli.command()
@click.argument("kind", type=click.Choice(["vehicle", "mission", "reference"]))
def schema(kind):
    """Print the JSON Schema of a vehicle or mission file (for editors), or the
    configuration reference page (Markdown, docs/configuration.md).
    """
    from auvplan.config.schema import reference_markdown, schema_text

    click.echo(reference_markdown() if kind == "reference" else schema_text(kind), nl=False)


def main(argv=None):
    """Console entry point."""
    return cli.main(args=argv, prog_name="auvplan")


__all__ = ["cli", "main", "ConfigError"]
