"""The `mjlearn` command: one subcommand module per verb, each with add_arguments() and main()."""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback

from mjlearn.errors import MjlearnError

# verb -> module under mjlearn.cli; each module defines HELP, add_arguments(parser) and main(args) -> int
COMMANDS = {
    "robots": "robots",
    "rollout": "rollout",
    "collect": "collect",
    "import": "import_log",
    "train": "train",
    "evaluate": "evaluate",
    "run": "run",
    "compare": "compare",
    "compare-models": "compare_models",
    "sweep": "sweep",
    "bench": "bench",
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
    for verb, module_name in COMMANDS.items():
        module = importlib.import_module(f"mjlearn.cli.{module_name}")
        command = sub.add_parser(verb, help=module.HELP, description=module.HELP)
        command.add_argument(  # SUPPRESS: a --debug before the verb is not reset by the verb's default
            "--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks for errors"
        )
        module.add_arguments(command)
        command.set_defaults(_main=module.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return int(args._main(args) or 0)
    except MjlearnError as error:
        if args.debug:
            traceback.print_exc()
        print(f"mjlearn {args.command}: error: {error}", file=sys.stderr)
        return error.exit_code
    except KeyboardInterrupt:
        print(f"mjlearn {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
