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
@click.option("--solver", type=click.Choice(["casadi", "ipopt"]), help="Ipopt backend.")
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
              help="Number p of switching times.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Result file.")
def stpp(mission, switches, output):
    """Solve the switching-time parameterisation STPP_p."""
    from .config import load_mission

    load_mission(mission)
    _fail("'stpp' is not yet available", EXIT_INTERNAL)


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
