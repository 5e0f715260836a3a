"""Command-line interface: ``wovenscan SUBCOMMAND ...``.

One module per subcommand in this package (meshio style). A subcommand module defines

- ``HELP`` : str -- one-line help shown by ``wovenscan --help``;
- ``add_arguments(parser)`` -- fills an :class:`argparse.ArgumentParser`;
- ``run(args) -> int`` -- does the work and returns the exit code
  (0 success, 1 "ran, but a check failed").

The command name is the module name with ``_`` replaced by ``-``. Modules whose name
starts with ``_`` are helpers, not commands. Subcommand modules import heavy
dependencies (open3d, pyvista, the solver) inside ``run`` so that ``--help`` is fast.

Errors: a :class:`~wovenscan.errors.WovenscanError` (or a bad argument) becomes one line
on stderr and exit code 2; ``--debug`` shows the traceback as well (same exit code).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys
import traceback
import warnings

from .. import __version__
from ..errors import WovenscanError
from ..errors import one_line as _one_line


def _command_modules() -> dict[str, str]:
    pkg = importlib.import_module(__name__)
    out = {}
    for info in pkgutil.iter_modules(pkg.__path__):
        if not info.name.startswith("_"):
            out[info.name.replace("_", "-")] = f"{__name__}.{info.name}"
    return dict(sorted(out.items()))


class _ArgumentParser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so errors go through one path."""

    def error(self, message):  # noqa: D401
        raise _UsageError(f"{self.prog}: {message}")


class _UsageError(Exception):
    pass


def build_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(
        prog="wovenscan",
        description="Scan-to-analysis pipeline for woven corner metamaterials.",
    )
    parser.add_argument("--version", action="version", version=f"wovenscan {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_ArgumentParser)
    for name, modname in _command_modules().items():
        mod = importlib.import_module(modname)
        p = sub.add_parser(name, help=getattr(mod, "HELP", ""), description=getattr(mod, "HELP", ""))
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show tracebacks on errors")
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (the console script passes it to ``sys.exit``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
    except _UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help / --version
        return int(exc.code or 0)
    debug = debug or getattr(args, "debug", False)
    logging.basicConfig(level=logging.WARNING - 10 * min(args.verbose, 2),
                        format="%(levelname)s: %(message)s")
    if args.command is None:
        parser.print_help()
        return 2
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.formatwarning = _format_warning
        try:
            return int(args._run(args) or 0)
        except WovenscanError as exc:
            if debug:  # the traceback, and still the exit code of a bad input
                traceback.print_exc(file=sys.stderr)
            print(f"error: {_one_line(exc)}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("error: interrupted", file=sys.stderr)
            return 130
        except BrokenPipeError:  # `wovenscan info ... | head`: the reader left; end quietly
            return _closed_pipe()
        except Exception as exc:  # an unexpected bug: still one line unless --debug
            if debug:
                traceback.print_exc(file=sys.stderr)
                return 2
            print(f"error: internal error {type(exc).__name__}: {_one_line(exc)} "
                  f"(run with --debug for the traceback)", file=sys.stderr)
            return 2


def _closed_pipe() -> int:
    """Exit status 141 (128 + SIGPIPE, as a shell tool killed by it) without the
    interpreter's second BrokenPipeError when it flushes stdout at exit."""
    import os

    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError):  # stdout is no file (captured): nothing to flush
        pass
    return 141


def _format_warning(message, category, filename, lineno, line=None):
    return f"warning: {message}\n"
