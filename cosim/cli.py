"""`cosim` command line: one sub-command per module in `cosim.commands`.

Each command module defines ``register(subparsers)``, which adds its parser and sets
``func`` (called with the parsed namespace, returns the exit code). Every fault is one line
on stderr with an exit code of its own (``cosim.run.faults``): bad arguments or scenario 2,
a component that cannot start 4, a bus that cannot be joined 5, results that cannot be written
6, interrupted 130 (SIGINT) or 143 (SIGTERM); a fault of the program itself 1, in one line too
(``COSIM_DEBUG=1`` shows its traceback). A reader of stdout that goes away (``| head``) ends
the command quietly, as the Unix tools do.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from cosim.commands import about, hard_exit

#: environment variable: set (not "0"), an internal error shows its traceback
DEBUG_VAR = "COSIM_DEBUG"

#: sub-command name -> module in cosim.commands
COMMANDS = {
    "plan": "plan",
    "run": "run",
    "node": "node",
    "watch": "watch",
    "fmus": "fmus",
    "report": "report",
    "export-ssp": "export_ssp",
    "export": "export",
    "export-fmu": "export_fmu",
    "crane-table": "crane_table",
    "paper": "paper",
    "sweep": "sweep",
    "bus": "bus",
    "ctl": "ctl",
}


class DefaultsFormatter(argparse.HelpFormatter):
    """``--help`` with each option's default, ``(default: X)``, where it has one worth saying
    (not None, False, an empty list) and its help does not say it already (the word
    "default", or the value in parentheses)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if (default is None or default is False or default == [] or default == ()
                or default is argparse.SUPPRESS or "default" in text.lower()
                or f"({default})" in text
                or (not action.option_strings and action.nargs not in ("?", "*"))):  # fmt: skip
            return text
        return f"{text} (default: %(default)s)"


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are a single line on stderr and exit code 2, and whose
    ``--help`` shows the defaults (:class:`DefaultsFormatter`)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", DefaultsFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every sub-command, or (``only``) of that one alone: then only its module
    is imported, so a command does not pay at start-up for the imports of the others."""
    from cosim import __version__

    parser = OneLineParser(prog="cosim", description=about(__doc__))
    parser.add_argument("--version", action="version", version=f"cosim {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=OneLineParser)
    for name, module in COMMANDS.items():
        if only is None or name == only:
            importlib.import_module(f"cosim.commands.{module}").register(sub, name)
    return parser


def run_command(args) -> int:
    """``args.func(args)`` with every fault turned into one line and its exit code."""
    from cosim.bus import BusError
    from cosim.fmi import FmuError
    from cosim.run.faults import ExitCode, Interrupted, StartupFailure
    from cosim.runfolder import WriteFailure

    prefix = f"cosim {args.command}: "
    try:
        return int(args.func(args) or 0)
    except WriteFailure as exc:  # before the first step (``cosim run``), or a report
        what = "; no step was run" if args.command == "run" else ""
        print(f"{prefix}error: {exc}{what}", file=sys.stderr)
        return ExitCode.WRITE
    except ValueError as exc:  # invalid flags or scenario (ScenarioError names file:line)
        print(f"{prefix}error: {exc}", file=sys.stderr)
        return ExitCode.USAGE
    except (FmuError, StartupFailure) as exc:
        print(f"{prefix}error: {exc}", file=sys.stderr)
        return ExitCode.STARTUP
    except BusError as exc:
        print(f"{prefix}error: {exc}", file=sys.stderr)
        return ExitCode.BUS
    except Interrupted as exc:
        print(f"{prefix}{exc} during start-up, before the first step: no results written",
              file=sys.stderr)  # fmt: skip
        return ExitCode.TERMINATED if exc.status == "terminated" else ExitCode.INTERRUPTED
    except KeyboardInterrupt:
        print(f"{prefix}interrupted (SIGINT)", file=sys.stderr)
        return ExitCode.INTERRUPTED
    except OSError as exc:  # a file named on the command line that cannot be read or written
        if isinstance(exc, BrokenPipeError):  # the reader of stdout went away (`| head`)
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return ExitCode.OK
        where = f": {exc.filename}" if exc.filename else ""
        print(f"{prefix}error: {exc.strerror or exc}{where}", file=sys.stderr)
        return ExitCode.USAGE
    except Exception as exc:  # a fault of this program: one line, the traceback on request
        if os.environ.get(DEBUG_VAR, "") not in ("", "0"):
            raise
        text = " ".join(str(exc).split())[:300]
        print(f"{prefix}internal error: {type(exc).__name__}: {text} (set {DEBUG_VAR}=1 for "
              "the traceback)", file=sys.stderr)  # fmt: skip
        return ExitCode.FAILED


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["run"] and not {"--no-plots", "--list", "-h", "--help"} & set(argv):
        from cosim._plotworker import prestart  # the plot worker loads matplotlib from now

        prestart()  # on, while this process imports, parses and steps (cosim/commands/run.py)
    parser = build_parser(argv[0] if argv and argv[0] in COMMANDS else None)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):  # no command (or a group without its sub-command)
        parser.print_help(sys.stderr)
        return 2
    code = run_command(args)
    if getattr(args, "hard_exit", False):
        hard_exit(code)
    return code


if __name__ == "__main__":
    sys.exit(main())
