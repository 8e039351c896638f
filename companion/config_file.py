"""`etgoa companion --config FILE`: the flags from a TOML file, for a service whose command line
should not change when its settings do.

The keys are the long flag names (`connect`, `link-timeout` or `link_timeout`, ...), with TOML
types: `arm = false` for `--no-arm`, `service = true` for `--service`. Flags on the command line
override the file, because the file becomes the parser's defaults. The spec stays an argument:
a unit file should say which mission it runs. A wrong key is one line naming the file and key.
"""
from __future__ import annotations

import argparse
import sys
import tomllib

NOT_IN_FILE = {"help", "config", "spec"}


class ConfigError(ValueError):
    pass


def _actions(parser) -> dict:
    """{dest-like key: action} of the long flags a file may set."""
    out = {}
    for a in parser._actions:  # argparse has no public list of its options
        longs = [o for o in a.option_strings if o.startswith("--")]  # --arm before --no-arm
        if longs and longs[0][2:] not in NOT_IN_FILE:
            out[longs[0][2:]] = a
    return out


def _value(a, value, where: str):
    flag = isinstance(a, (argparse._StoreTrueAction, argparse.BooleanOptionalAction))
    if flag:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: must be true or false, not {value!r:.40}")
        return value
    if isinstance(value, (bool, dict, list)) or value is None:
        raise ConfigError(f"{where}: must be a string or a number, not {value!r:.40}")
    if a.type is not None:
        try:
            value = a.type(value if isinstance(value, str) else str(value))  # argparse types read text
        except (ValueError, TypeError) as e:
            raise ConfigError(f"{where}: {e}") from None
    elif not isinstance(value, str):
        raise ConfigError(f"{where}: must be a string (quoted), not {value!r:.40}")
    if a.choices is not None and value not in a.choices:
        raise ConfigError(f"{where}: must be one of {', '.join(map(str, a.choices))}, not {value!r:.40}")
    return value


def load(path: str, parser) -> dict:
    """{dest: value} of a config file; ConfigError names the file and the key."""
    try:
        with open(path, "rb") as f:
            table = tomllib.load(f)
    except OSError as e:
        raise ConfigError(f"{path}: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not TOML ({e})") from None
    actions, out = _actions(parser), {}
    for key, value in table.items():
        a = actions.get(key.replace("_", "-"))
        if a is None:
            why = "is set on the command line" if key in NOT_IN_FILE else "is not a flag of etgoa companion"
            raise ConfigError(f"{path}: key {key!r} {why} (keys are the long flag names: connect, authority, ...)")
        out[a.dest] = _value(a, value, f"{path}: key {key!r}")
    return out


def parse(parser, argv):
    """Parse `argv`; with --config, the file's values are the defaults the flags override."""
    first, _ = parser.parse_known_args(argv)
    if getattr(first, "config", None) is None:
        return parser.parse_args(argv)
    try:
        parser.set_defaults(**load(first.config, parser))
    except ConfigError as e:
        print(f"{parser.prog}: --config {e}", file=sys.stderr)
        raise SystemExit(2) from None
    return parser.parse_args(argv)
