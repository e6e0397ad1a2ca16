"""The ``auvplan`` command line: a thin Click layer over the library.

Commands parse their options, call the library and map its exceptions to exit codes
(README, "Exit codes"): 0 success, 1 internal error, 2 bad input, 3 not converged,
130/143 interrupted. Errors are one line on stderr; ``--debug`` shows the traceback.
"""
from __future__ import annotations

import json
import sys
import traceback

import click

from . import __version__
from .errors import EXIT_INTERNAL, EXIT_NOT_CONVERGED, EXIT_OK, AuvplanError, ConfigError

REPORT_URL = "the auvplan issue tracker"


class _Group(click.Group):
    """Click group that turns every failure into one line on stderr and an exit code."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True,
             **extra):
        argv = list(sys.argv[1:] if args is None else args)
        debug = "--debug" in argv
        try:
            rv = super().main(argv, prog_name, complete_var, standalone_mode=False, **extra)
        except click.UsageError as exc:
            cmd = f" {exc.ctx.command.name}" if exc.ctx and exc.ctx.parent else ""
            _fail(f"usage{cmd}: {exc.format_message()}", exc.exit_code)
        except click.ClickException as exc:
            _fail(exc.format_message(), exc.exit_code)
        except (KeyboardInterrupt, click.exceptions.Abort):
            _fail("interrupted", 130)
        except AuvplanError as exc:
            if debug:
                traceback.print_exc()
            _fail(str(exc), exc.exit_code)
        except Exception as exc:  # a bug: say so, and where to report it
            if debug:
                traceback.print_exc()
            where = traceback.extract_tb(exc.__traceback__)[-1]
            _fail(f"internal error: {type(exc).__name__}: {exc} (at "
                  f"{where.filename.rsplit('/', 1)[-1]}:{where.lineno}; please report it "
                  f"to {REPORT_URL}, with the --debug output)", EXIT_INTERNAL)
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


def _positive_int(minimum):
    def convert(ctx, param, value):
        if value is None:
            return None
        if value < minimum:
            raise click.BadParameter(f"must be at least {minimum}, not {value}")
        return value

    return convert


def _grid_list(ctx, param, value):
    if value is None:
        return None
    try:
        grids = tuple(int(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"must be grid sizes separated by commas, not {value!r}")
    if any(n < 2 for n in grids) or any(b <= a for a, b in zip(grids, grids[1:])):
        raise click.BadParameter("grid sizes must be at least 2 and increase")
    return grids


def _progress(quiet):
    if quiet:
        return None
    return lambda msg: click.echo(f"auvplan: {msg}", err=True)


def _emit(payload: dict, as_json: bool, line: str):
    if as_json:
        click.echo(json.dumps(payload, sort_keys=True))
    else:
        click.echo(line)


@cli.command()
@click.argument("mission", required=False)
@click.option("--nodes", type=int, callback=_positive_int(2),
              help="Grid size N of a single solve.")
@click.option("--refine", callback=_grid_list, metavar="N1,N2,...",
              help="Refinement schedule, e.g. 100,400,1000,4000.")
@click.option("--solver", type=click.Choice(["casadi", "casadi-map", "ipopt"]),
              help="Ipopt backend.")
@click.option("--time-limit", type=float, help="Wall-clock limit per Ipopt solve, s.")
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="Result file (default: <mission>-nlp.h5).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--quiet", "-q", is_flag=True, help="No progress on stderr.")
def nlp(mission, nodes, refine, solver, time_limit, output, as_json, quiet):
    """Solve the discretised time-optimal NLP (Heun's scheme) with Ipopt."""
    from .config import load_mission, with_overrides
    from .io import write_nlp
    from .nlp.method import solve_nlp

    if nodes is not None and refine is not None:
        raise click.UsageError("give either --nodes or --refine, not both")
    mission_ = load_mission(mission)
    settings = with_overrides(mission_.nlp, refine=(nodes,) if nodes else refine,
                              solver=solver, time_limit=time_limit)
    out = output or f"{mission_.name}-nlp.h5"
    result = solve_nlp(mission_, settings, progress=_progress(quiet))
    write_nlp(out, result)
    payload = {"method": "nlp", "final_time": result.final_time if result.converged else None,
               "status": result.status, "output": str(out), "nodes": result.nodes,
               "iterations": [lv.iterations for lv in result.levels],
               "wall_time": round(result.wall_time, 3), "mission": mission_.name}
    _emit(payload, as_json, f"{result.message} -> {out}")
    return EXIT_OK if result.converged else EXIT_NOT_CONVERGED


@cli.command()
@click.argument("mission", required=False)
@click.option("--switches", "-p", type=int, callback=_positive_int(1),
              help="Number p of switching times (p + 1 arcs).")
@click.option("--from", "from_nlp", type=click.Path(dir_okay=False),
              help="NLP result whose switching structure seeds the starts.")
@click.option("--starts", type=int, callback=_positive_int(1),
              help="Number of deterministic starts.")
@click.option("--ramp", type=float, help="Duration of linear thrust ramps at junctions, s.")
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="Result file (default: <mission>-stpp<P>.h5).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@click.option("--quiet", "-q", is_flag=True, help="No progress on stderr.")
def stpp(mission, switches, from_nlp, starts, ramp, output, as_json, quiet):
    """Solve STPP_p, the switching-time parameterisation: p switching times, constant
    thrust on each arc, arcs integrated with DOP853."""
    from .config import load_mission, load_mission_text, with_overrides
    from .io import read_nlp, write_stpp
    from .stpp.method import solve_stpp

    if ramp is not None and not ramp >= 0:
        raise click.BadParameter("must not be negative", param_hint="'--ramp'")
    nlp_result = read_nlp(from_nlp) if from_nlp else None
    if nlp_result is not None and mission is None:
        mission_ = load_mission_text(nlp_result.mission_yaml, f"{from_nlp}:/config/mission")
    else:
        mission_ = load_mission(mission)
    if nlp_result is not None:
        _check_same_problem(mission_, nlp_result, from_nlp)
    settings = with_overrides(mission_.stpp, switches=switches, starts=starts, ramp=ramp)
    out = output or f"{mission_.name}-stpp{settings.switches}.h5"
    result = solve_stpp(mission_, settings, nlp=nlp_result, progress=_progress(quiet))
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


def _check_same_problem(mission, nlp_result, path):
    import numpy as np

    from .config import load_mission_text

    stored = load_mission_text(nlp_result.mission_yaml, f"{path}:/config/mission")
    same = (stored.vehicle == mission.vehicle
            and np.array_equal(stored.initial_state, mission.initial_state)
            and np.array_equal(stored.final_state, mission.final_state))
    if not same:
        raise ConfigError(f"was computed for another mission or vehicle "
                          f"('{stored.name}'), not for '{mission.name}'", file=str(path))
    if not nlp_result.converged:
        raise ConfigError(f"holds an NLP that did not converge ({nlp_result.status})",
                          file=str(path))


@cli.command()
@click.argument("mission", required=False)
def validate(mission):
    """Load and validate a mission (and its vehicle), then print it resolved."""
    from .config import load_mission

    click.echo(load_mission(mission).to_yaml(), nl=False)


def main(argv=None):
    """Console entry point."""
    return cli.main(args=argv, prog_name="auvplan")


__all__ = ["cli", "main", "ConfigError"]
