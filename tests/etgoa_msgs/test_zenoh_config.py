"""etgoa_msgs.zenoh_config: every config has multicast off and explicit loopback endpoints."""
from __future__ import annotations

import argparse
import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from etgoa_msgs import zenoh_config as zc


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    zc.add_zenoh_arguments(parser)
    return parser.parse_args(list(argv))


def read(config, key):
    return json.loads(config.get_json(key))


@pytest.mark.parametrize("argv, role, mode, listen, connect", [
    ((), None, "peer", [], []),
    ((), "companion", "peer", [], [zc.DEFAULT_ENDPOINT]),
    ((), "gcs", "router", [zc.DEFAULT_ENDPOINT], []),
    (("--zenoh-mode", "client"), "gcs", "client", [], [zc.DEFAULT_ENDPOINT]),
    (("--zenoh-connect", "tcp/127.0.0.1:9000"), "gcs", "client", [], ["tcp/127.0.0.1:9000"]),
    (("--zenoh-connect", "tcp/127.0.0.1:9000"), "companion", "peer", [], ["tcp/127.0.0.1:9000"]),
    (("--zenoh-mode", "client", "--zenoh-connect", "tcp/127.0.0.1:1", "--zenoh-connect", "tcp/127.0.0.1:2"),
     "companion", "client", [], ["tcp/127.0.0.1:1", "tcp/127.0.0.1:2"]),
    (("--zenoh-listen", "tcp/127.0.0.1:9001"), "gcs", "router", ["tcp/127.0.0.1:9001"], []),
    (("--zenoh-listen", "tcp/127.0.0.1:9001"), "companion", "peer", ["tcp/127.0.0.1:9001"], []),
    (("--zenoh-mode", "peer", "--zenoh-listen", "tcp/127.0.0.1:9001"), "gcs", "peer", ["tcp/127.0.0.1:9001"], []),
    (("--zenoh-mode", "router", "--zenoh-listen", "tcp/127.0.0.1:9001"), "gcs", "router", ["tcp/127.0.0.1:9001"], []),
])
def test_role_defaults_and_flags(argv, role, mode, listen, connect):
    config = zc.config_from_args(parse(*argv), role=role)
    assert read(config, "mode") == mode
    assert read(config, "listen/endpoints") == listen
    assert read(config, "connect/endpoints") == connect
    assert read(config, "scouting/multicast/enabled") is False


def test_multicast_only_when_asked():
    assert read(zc.config_from_args(parse("--zenoh-multicast")), "scouting/multicast/enabled") is True
    assert read(zc.make_config(), "scouting/multicast/enabled") is False


def test_lease_is_short_so_lost_vehicles_drop_out():
    assert read(zc.make_config(), "transport/link/tx/lease") == zc.LEASE_MS <= 5000


@pytest.mark.parametrize("kwargs, text", [
    ({"mode": "broker"}, "mode"),
    ({"mode": "client"}, "client needs"),
    ({"listen": ["nonsense"]}, "listen/endpoints"),
    ({"connect": ["tcp/127.0.0.1:1", "127.0.0.1:2"]}, "connect/endpoints"),
])
def test_bad_settings_raise_value_error(kwargs, text):
    with pytest.raises(ValueError, match=text):
        zc.make_config(**kwargs)


def test_base_file_keeps_its_endpoints_but_not_multicast(tmp_path):
    path = tmp_path / "z.json5"
    path.write_text('{mode: "client", connect: {endpoints: ["tcp/127.0.0.1:7999"]}, '
                    'scouting: {multicast: {enabled: true}}}')
    config = zc.config_from_args(parse("--zenoh-config", str(path)), role="gcs")
    assert read(config, "mode") == "client"
    assert read(config, "connect/endpoints") == ["tcp/127.0.0.1:7999"]
    assert read(config, "scouting/multicast/enabled") is False
    config = zc.config_from_args(parse("--zenoh-config", str(path), "--zenoh-connect", "tcp/127.0.0.1:1"))
    assert read(config, "connect/endpoints") == ["tcp/127.0.0.1:1"]


@settings(max_examples=60, deadline=None)
@given(mode=st.sampled_from([None, *zc.MODES]),
       listen=st.lists(st.integers(1, 65535), max_size=2), connect=st.lists(st.integers(1, 65535), max_size=2),
       role=st.sampled_from(list(zc.ROLE_DEFAULTS)))
def test_no_flag_combination_reaches_beyond_loopback_or_enables_multicast(mode, listen, connect, role):
    argv = [] if mode is None else ["--zenoh-mode", mode]
    for port in listen:
        argv += ["--zenoh-listen", f"tcp/127.0.0.1:{port}"]
    for port in connect:
        argv += ["--zenoh-connect", f"tcp/127.0.0.1:{port}"]
    try:
        config = zc.config_from_args(parse(*argv), role=role)
    except ValueError as exc:  # only a client with nowhere to connect is refused
        assert "client" in str(exc)
        return
    assert read(config, "scouting/multicast/enabled") is False
    endpoints = read(config, "listen/endpoints") + read(config, "connect/endpoints")
    assert all(ep.startswith("tcp/127.0.0.1:") for ep in endpoints)
    if read(config, "mode") != "client":
        assert read(config, "listen/endpoints") is not None


def test_embedded_router_relays_between_clients(sessions):
    with zc.embedded_router() as router:
        assert router.endpoint.startswith("tcp/127.0.0.1:")
        a = sessions(router.client_config())
        b = sessions(router.client_config())
        got = []
        b.declare_subscriber("t/**", lambda s: got.append(s.payload.to_string()))
        import time
        deadline = time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            a.put("t/x", "hello")
            time.sleep(0.05)
        assert "hello" in got


def test_file_names_in_a_config_file_are_read_beside_it_not_in_the_working_folder(tmp_path, monkeypatch):
    """docs/feed.md's secured setup names "ca.pem" etc. in its JSON5 files: they are the files next to
    the config, wherever the command runs; a missing one is named with its key at start."""
    conf_dir = tmp_path / "site"
    conf_dir.mkdir()
    (conf_dir / "ca.pem").write_text("not checked here")
    (conf_dir / "rover1.json5").write_text(
        '{ mode: "client", connect: { endpoints: ["tls/127.0.0.1:7447"] },\n'
        '  transport: { link: { tls: { root_ca_certificate: "ca.pem" } } } }\n')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    config = zc.make_config(None, None, None, base_file=str(conf_dir / "rover1.json5"))
    assert json.loads(config.get_json("transport/link/tls/root_ca_certificate")) == str(conf_dir / "ca.pem")

    (conf_dir / "ca.pem").unlink()
    with pytest.raises(ValueError) as e:
        zc.make_config(None, None, None, base_file=str(conf_dir / "rover1.json5"))
    assert str(e.value) == (f"zenoh config {conf_dir / 'rover1.json5'}: transport/link/tls/root_ca_certificate: "
                            f"no such file {conf_dir / 'ca.pem'}")
