"""Reading the project's small TOML files (priors, populations) with one-line errors naming file and field.

Each reader passes its own error class, so a caller still catches PriorError or PopulationError."""
from __future__ import annotations

import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def read_toml(path: Path, error: type[Exception]) -> dict:
    try:
        return tomllib.loads(path.read_text())
    except OSError as e:
        raise error(f"{path}: cannot read: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise error(f"{path}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as e:
        raise error(f"{path}: not TOML: {e}") from None


def table(path, where: str, value, error: type[Exception]) -> dict:
    if not isinstance(value, dict):
        raise error(f"{path}: {where}: expected a table")
    return value


def no_unknown(path, where: str, t: dict, allowed, error: type[Exception]) -> None:
    extra = sorted(set(t) - set(allowed))
    if extra:
        raise error(f"{path}: {where + '.' if where else ''}{extra[0]}: unknown field "
                    f"(allowed: {', '.join(sorted(allowed))})")
