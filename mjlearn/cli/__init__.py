"""The `mjlearn` command: one subcommand module per verb, each with add_arguments() and main().

Exit codes (docs/errors.md): 0 success, 1 the flight or experiment failed, 2 bad input, 3 bad file,
4 the machine (environment or I/O: no ffmpeg, a full disk, a read-only path), 70 an internal error
(a bug: its traceback is shown), 130 interrupted. Every error but a bug is one line on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback

from mjlearn.cli.interrupts import Interrupts, caused_by_interrupt  # before anything heavy is imported
from mjlearn.core.budgets import allocation_failure  # imports nothing heavy
from mjlearn.errors import EXIT_ENVIRONMENT, EXIT_INTERNAL, EXIT_INTERRUPTED, MjlearnError

# verb -> module under mjlearn.cli; each module defines HELP, add_arguments(parser) and main(args) -> int,
# and optionally resolved_config(args) -> dict (then the verb takes --config FILE.toml and --print-config)
COMMANDS = {
    "robots": "robots",
    "rollout": "rollout",
    "collect": "collect",
    "import": "import_log",
    "train": "train",
    "evaluate": "evaluate",
    "run": "run",
    "compare": "compare",
    "study": "study",
    "compare-models": "compare_models",
    "sweep": "sweep",
    "bench": "bench",
    "export": "export",
    "calibrate": "calibrate",
}


class _Parser(argparse.ArgumentParser):
    """Flags that do not parse get one line on stderr and exit code 2, no usage dump."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="mjlearn", description="Learn flying-robot dynamics in MuJoCo and fly them with MPC."
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks for errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    from mjlearn.cli.args import add_config_flags  # imported after the interrupt handler is in place

    for verb, module_name in COMMANDS.items():
        module = importlib.import_module(f"mjlearn.cli.{module_name}")
        command = sub.add_parser(verb, help=module.HELP, description=module.HELP)
        command.add_argument(  # SUPPRESS: a --debug before the verb is not reset by the verb's default
            "--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks for errors"
        )
        module.add_arguments(command)
        command.set_defaults(_main=module.main)
        if hasattr(module, "resolved_config"):  # --config FILE.toml and --print-config (cli.args)
            add_config_flags(command)
            command.set_defaults(_parser=command, _resolved_config=module.resolved_config)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one verb and return its exit code. Ctrl-C at any moment, imports included, returns 130
    after one line; with `argv` None (the `mjlearn` program) SIGINT stays ignored afterwards."""
    words = sys.argv[1:] if argv is None else argv
    verb = next((w for w in words if not w.startswith("-")), None)  # named in messages before parsing
    call = argparse.Namespace(command=verb if verb in COMMANDS else None, debug=False)
    interrupts = Interrupts(final=argv is None)
    with interrupts:
        try:
            code = _report(call, lambda: _run(argv, call, interrupts))
        except KeyboardInterrupt:
            code = EXIT_INTERRUPTED
        if code == EXIT_INTERRUPTED or interrupts.received:
            _say(call, "interrupted")
            code = EXIT_INTERRUPTED
    return code


def _say(call: argparse.Namespace, message: str) -> None:
    print(f"mjlearn {call.command}: {message}" if call.command else f"mjlearn: {message}", file=sys.stderr)


def _run(argv: list[str] | None, call: argparse.Namespace, interrupts: Interrupts) -> int:
    try:
        parser = build_parser()
        interrupts.checkpoint()  # a Ctrl-C during the imports stops here at the latest
        args = parser.parse_args(argv)
        args._argv = list(sys.argv[1:] if argv is None else argv)  # the command, as results record it
        call.command, call.debug = args.command, getattr(args, "debug", False)
        if args.command is None:
            parser.print_help()
            return 0
        if hasattr(args, "_resolved_config"):
            from mjlearn.cli.args import apply_config_file

            apply_config_file(args, args._parser)
            if args.print_config:
                from mjlearn.core.fileio import dumps

                print(dumps(args._resolved_config(args), indent=2))
                return 0
        from mjlearn.cli.args import input_files
        from mjlearn.core.fileio import protected_inputs

        with protected_inputs(input_files(args)):  # no output of the verb replaces one of its inputs
            return int(args._main(args) or 0)
    except Exception:
        if interrupts.received:  # whatever failed, it failed because of (or after) the Ctrl-C
            raise KeyboardInterrupt from None
        raise


def _report(call: argparse.Namespace, run) -> int:
    """The exit code of `run()`, with every error but a bug in one line."""
    try:
        return run()
    except MjlearnError as error:
        if call.debug:
            traceback.print_exc()
        _say(call, f"error: {error}")
        return error.exit_code
    except OSError as error:  # what no check could foresee: the disk filled, a file vanished
        if call.debug:
            traceback.print_exc()
        from mjlearn.core.fileio import (
            describe_os_error,
        )  # not at the top: nothing slows the way to Ctrl-C handling

        where = f"{error.filename!r}: " if error.filename else ""
        _say(call, f"error: {where}{describe_os_error(error)}")
        return EXIT_ENVIRONMENT
    except Exception as error:  # a bug: show where, and say it is one (unless memory ran out)
        if caused_by_interrupt(error):
            raise KeyboardInterrupt from None
        tried = allocation_failure(error)  # numpy's MemoryError, torch's allocators
        if tried is not None:
            if call.debug:
                traceback.print_exc()
            tried = f" ({tried})" if tried else ""
            _say(
                call,
                f"error: out of memory{tried}: ask for less (episodes, samples, model size) or free memory",
            )
            return EXIT_ENVIRONMENT
        traceback.print_exc()
        _say(call, f"internal error (a bug in mjlearn, please report it): {type(error).__name__}: {error}")
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
