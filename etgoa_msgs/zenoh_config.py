"""The one place that builds zenoh configurations, for every etgoa command.

Every session etgoa opens goes through `make_config`: multicast scouting is off unless asked
for, the listen endpoints are always explicit (an empty list means "listen nowhere"; zenoh's
own default is every interface), and nothing here ever names an address other than
127.0.0.1. Commands add the same flags with `add_zenoh_arguments(parser)` and turn them into a
config with `config_from_args(args, role=...)`; the role picks what the user did not say:

    flags given                  companion (and None*)          gcs
    none                         peer, connect :7447            router, listen :7447
    --zenoh-connect only         peer                           client
    --zenoh-listen (+ connect)   peer                           router
    --zenoh-mode client alone    client, connect :7447          client, connect :7447
    (:7447 is tcp/127.0.0.1:7447; *role None: peer with no endpoint when no flag is given)

so on one machine `etgoa gcs` and any number of `etgoa companion` find each other with no
flag, and across machines every node is pointed at a zenoh router with `--zenoh-connect`.
`embedded_router()` opens an in-process router on a free loopback port (tests, `etgoa run`).
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import zenoh

from etgoa_msgs.ports import free_tcp_endpoint

MODES = ("peer", "client", "router")
LOOPBACK = "127.0.0.1"
DEFAULT_PORT = 7447
DEFAULT_ENDPOINT = f"tcp/{LOOPBACK}:{DEFAULT_PORT}"
LEASE_MS = 3000  # a vanished node (and its liveliness token) is dropped after at most this long
RETRY_INIT_MS, RETRY_MAX_MS = 250, 2000  # peers re-dial missing endpoints this often

ROLE_DEFAULTS: dict[str | None, dict] = {
    None: {"mode": "peer", "listen": (), "connect": ()},
    "companion": {"mode": "peer", "listen": (), "connect": (DEFAULT_ENDPOINT,)},
    "gcs": {"mode": "router", "listen": (DEFAULT_ENDPOINT,), "connect": ()},
}


def make_config(
    mode: str | None = "peer",
    listen: Iterable[str] | None = (),
    connect: Iterable[str] | None = (),
    *,
    multicast: bool = False,
    lease_ms: int | None = LEASE_MS,
    base_file: str | None = None,
) -> zenoh.Config:
    """A zenoh Config: `mode` in peer|client|router, explicit endpoints, multicast off.

    `base_file` (a zenoh JSON5 config file) is loaded first; then `mode`, `listen` and
    `connect` override it unless None (None keeps the file's value; with no file, None is
    "peer" / no endpoint). Multicast scouting is set to `multicast` in every case.
    Raises ValueError on a bad mode or endpoint.
    """
    if mode is not None and mode not in MODES:
        raise ValueError(f"zenoh mode must be one of {'|'.join(MODES)}, not {mode!r}")
    if base_file is None:
        mode = mode or "peer"
        listen, connect = list(listen or ()), list(connect or ())
        if mode == "client" and not connect and not multicast:
            raise ValueError("a zenoh client needs at least one --zenoh-connect endpoint")
    try:
        config = zenoh.Config.from_file(base_file) if base_file else zenoh.Config()
    except Exception as exc:
        raise ValueError(f"cannot read zenoh config {base_file}: {_first_line(exc)}") from None
    if base_file:
        _files_beside(config, Path(base_file))
    if mode is not None:
        _insert(config, "mode", mode)
    if listen is not None:
        _insert(config, "listen/endpoints", list(listen))
    if connect is not None:
        _insert(config, "connect/endpoints", list(connect))
    _insert(config, "connect/retry", {"period_init_ms": RETRY_INIT_MS, "period_max_ms": RETRY_MAX_MS,
                                      "period_increase_factor": 2})
    _insert(config, "scouting/multicast/enabled", bool(multicast))
    if lease_ms is not None:
        _insert(config, "transport/link/tx/lease", int(lease_ms))
    if base_file is None or "shared_memory" not in Path(base_file).read_text(errors="replace"):
        # zenoh 1.x puts every message over 3 KiB (a belief map, a status reply) into a 16 MiB
        # shared-memory pool of the sender's, which every receiver on the host, the router too,
        # maps and keeps for its own lifetime (eclipse-zenoh/zenoh#2787): a router or ground
        # station grew ~19 MB per companion that ever ran. Over loopback TCP the copy costs little.
        _insert(config, "transport/shared_memory/transport_optimization/enabled", False)
    return config


FILE_KEYS = (  # settings that name a file: certificates, keys, the password dictionary
    "transport/link/tls/root_ca_certificate", "transport/link/tls/listen_certificate",
    "transport/link/tls/listen_private_key", "transport/link/tls/connect_certificate",
    "transport/link/tls/connect_private_key", "transport/auth/usrpwd/dictionary_file",
)


def _files_beside(config: zenoh.Config, path: Path) -> None:
    """Resolve the file names a config file gives against that file's folder, as one would read them,
    not against wherever the command was started; a file that is not there is named now, with its
    key, instead of surfacing later as a router that never answers."""
    for key in FILE_KEYS:
        try:
            value = json.loads(config.get_json(key))
        except Exception:  # noqa: BLE001 - a key this zenoh version does not know
            continue
        if not isinstance(value, str) or not value:
            continue
        target = Path(value).expanduser()
        if not target.is_absolute():
            target = (path.parent / target).resolve()
        if not target.is_file():
            raise ValueError(f"zenoh config {path}: {key}: no such file {target}")
        _insert(config, key, str(target))


def _insert(config: zenoh.Config, key: str, value) -> None:
    try:
        config.insert_json5(key, json.dumps(value))
    except Exception as exc:  # zenoh reports bad values as ZError with a JSON5 parse message
        raise ValueError(f"bad zenoh setting {key}={value!r}: {_first_line(exc)}") from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text.split(" at /", 1)[0]


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> None:
    """Add --zenoh-mode, --zenoh-listen EP..., --zenoh-connect EP..., --zenoh-config, --zenoh-multicast."""
    group = parser.add_argument_group("zenoh")
    group.add_argument("--zenoh-mode", choices=MODES, default=None,
                       help="zenoh session mode (default depends on the command; see docs/feed.md)")
    group.add_argument("--zenoh-listen", metavar="EP", action="append", default=[],
                       help="listen on this endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)")
    group.add_argument("--zenoh-connect", metavar="EP", action="append", default=[],
                       help="connect to this endpoint, e.g. tcp/<router-host>:7447 (repeatable)")
    group.add_argument("--zenoh-config", metavar="FILE", default=None,
                       help="zenoh JSON5 config file to start from (the flags above override it)")
    group.add_argument("--zenoh-multicast", action="store_true",
                       help="enable zenoh multicast scouting (off by default)")


@dataclass(frozen=True)
class Settings:
    """What `config_from_args` decided, for messages and tests."""
    mode: str | None  # None only with a base file that sets it
    listen: tuple[str, ...]
    connect: tuple[str, ...]
    multicast: bool = False
    base_file: str | None = None

    def config(self) -> zenoh.Config:
        if self.base_file:  # flags not given keep the file's values
            return make_config(self.mode, self.listen or None, self.connect or None,
                               multicast=self.multicast, base_file=self.base_file)
        return make_config(self.mode, self.listen, self.connect, multicast=self.multicast)

    def describe(self) -> str:
        parts = [self.mode or "mode from file"]  # --zenoh-config alone: the file sets the mode
        if self.base_file:
            parts.append(f"config {self.base_file}")
        if self.listen:
            parts.append("listen " + ",".join(self.listen))
        if self.connect:
            parts.append("connect " + ",".join(self.connect))
        return " ".join(parts)


def settings_from_args(args: argparse.Namespace, role: str | None = None) -> Settings:
    """Resolve the flags of `add_zenoh_arguments` with the defaults of `role` (see module doc)."""
    if role not in ROLE_DEFAULTS:
        raise ValueError(f"unknown zenoh role {role!r}")
    defaults = ROLE_DEFAULTS[role]
    listen = tuple(getattr(args, "zenoh_listen", None) or ())
    connect = tuple(getattr(args, "zenoh_connect", None) or ())
    mode = getattr(args, "zenoh_mode", None)
    base_file = getattr(args, "zenoh_config", None)
    multicast = bool(getattr(args, "zenoh_multicast", False))
    if not listen and not connect and not base_file:
        listen, connect = tuple(defaults["listen"]), tuple(defaults["connect"])
        mode = mode or defaults["mode"]
        if mode == "client" and not connect:  # a client listens nowhere: dial the default instead
            listen, connect = (), (DEFAULT_ENDPOINT,)
    elif mode is None and not base_file:
        # a ground station given only somewhere to connect to is a plain client of it; one
        # that listens is a router (it relays to other ground stations); the rest are peers
        if role == "gcs":
            mode = "client" if connect and not listen else "router"
        else:
            mode = "peer"
    return Settings(mode, listen, connect, multicast, base_file)


def config_from_args(args: argparse.Namespace, role: str | None = None) -> zenoh.Config:
    """A zenoh Config from the flags of `add_zenoh_arguments` (ValueError on a bad value)."""
    return settings_from_args(args, role).config()


def open_session(config: zenoh.Config) -> zenoh.Session:
    """zenoh.open, with zenoh's error text shortened to its first line (raises RuntimeError)."""
    try:
        return zenoh.open(config)
    except Exception as exc:
        raise RuntimeError(f"cannot open zenoh session: {_first_line(exc)}") from None


class EmbeddedRouter:
    """An in-process zenoh router on loopback: other sessions connect to `endpoint` as clients.

    A router-mode session relays between its clients and can itself subscribe and publish, so
    `etgoa run` can host the gcs view on it. Use as a context manager or call `close()`.
    """

    def __init__(self, listen_ep: str | None = None, *, attempts: int = 5):
        last: Exception | None = None
        for _ in range(1 if listen_ep else attempts):
            endpoint = listen_ep or free_tcp_endpoint()
            try:
                self.session = open_session(make_config("router", listen=[endpoint]))
                self.endpoint = endpoint
                return
            except RuntimeError as exc:  # the port was taken in between: pick another
                last = exc
                time.sleep(0.05)
        raise RuntimeError(f"cannot start an embedded zenoh router: {last}")

    def client_config(self) -> zenoh.Config:
        """Config for a session that joins this router as a client."""
        return make_config("client", connect=[self.endpoint])

    def close(self) -> None:
        try:
            self.session.close()
        except Exception:
            pass

    def __enter__(self) -> "EmbeddedRouter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def embedded_router(listen_ep: str | None = None) -> EmbeddedRouter:
    """Start an `EmbeddedRouter` on `listen_ep` or on a free tcp/127.0.0.1 port."""
    return EmbeddedRouter(listen_ep)

