"""`etgoa validate SPEC...`: check mission-spec files; one line per problem, exit 2 if any.

Valid files print `OK <file>` on stdout. Problems go to stderr, one line each, in the form
`FILE:LINE: field.path: what is wrong` (LINE left out where no line can be known, e.g. a
missing table). Unreadable files (missing, a directory, not UTF-8) and invalid TOML are
problems like any other: the command never ends in a traceback.
"""
from __future__ import annotations

import sys

import mission_specs
from mission_specs import SpecError, load_spec


def configure(parser) -> None:
    parser.add_argument("specs", nargs="+", metavar="SPEC", help="mission-spec files (TOML), or names of shipped specs, to check")
    parser.add_argument("-q", "--quiet", action="store_true", help="print nothing for valid files")


def check(path: str) -> list[str]:
    """The problems of one spec file ([] when it is valid)."""
    try:
        load_spec(path)
    except SpecError as e:
        return list(e.problems)
    except Exception as e:  # a validator bug must still give one line, not a traceback
        return [f"{path}: <internal>: the validator failed ({type(e).__name__}: {e}); please report this"]
    return []


def main(args) -> int:
    status = 0
    for path in map(str, map(mission_specs.resolve, args.specs)):
        problems = check(path)
        if problems:
            status = 2
            for line in problems:
                print(line.replace("\n", "\\n"), file=sys.stderr)
        elif not args.quiet:
            print(f"OK {path}")
    return status
