"""The ``auvplan`` command line: a thin Click layer over the library.

Commands parse their options, call the library and map its exceptions to exit codes
(README, "Exit codes"): 0 success, 1 internal error, 2 bad input, 3 not converged,
130/143 interrupted. Errors are one line on stderr; ``--debug`` shows the traceback.
"""
from __future__ import annotations

import sys
import traceback

import click

from . import __version__
from .errors import EXIT_INTERNAL, AuvplanError, ConfigError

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


@cli.command()
@click.argument("mission", required=False)
@click.option("--nodes", type=int, callback=_positive_int(2),
              help="Grid size N of a single solve.")
@click.option("--solver", type=click.Choice(["casadi", "ipopt"]), help="Ipopt backend.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Result file.")
def nlp(mission, nodes, solver, output):
    """Solve the discretised time-optimal NLP (Heun's scheme) with Ipopt."""
    from .config import load_mission

    load_mission(mission)
    _fail("'nlp' is not yet available", EXIT_INTERNAL)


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
