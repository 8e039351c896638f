"""The secured feed deployment of docs/feed.md "Security", built for a test: certificates from
`openssl`, a password dictionary, and the JSON5 configs of the router, companions and ground stations.

The router accepts only TLS and only users in its dictionary; its access control lets the
companion of vehicle V (user V) publish, declare tokens and answer queries under
`etgoa/V/**` alone, and ground stations (user `gcs`) only subscribe and query.
"""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

GCS_USER = "gcs"
VEHICLE_IN = ["put", "delete", "declare_queryable", "reply", "liveliness_token"]
VEHICLE_OUT = ["query", "declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]
GCS_IN = ["declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query"]
GCS_OUT = ["put", "delete", "reply", "liveliness_token", "declare_queryable"]


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


def make_certificates(d: Path) -> dict:
    """A CA and a router certificate for 127.0.0.1 / localhost, signed by it (PEM files in `d`)."""
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", "/CN=etgoa test CA",
             "-keyout", "ca.key", "-out", "ca.pem", "-addext", "basicConstraints=critical,CA:TRUE",
             "-addext", "keyUsage=critical,keyCertSign,cRLSign", cwd=d)
    _openssl("req", "-newkey", "rsa:2048", "-nodes", "-subj", "/CN=localhost", "-keyout", "router.key",
             "-out", "router.csr", cwd=d)
    (d / "router.ext").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\nbasicConstraints=CA:FALSE\n"
                                  "keyUsage=digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth\n")
    _openssl("x509", "-req", "-in", "router.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
             "-days", "2", "-extfile", "router.ext", "-out", "router.pem", cwd=d)
    return {"ca": str(d / "ca.pem"), "router_cert": str(d / "router.pem"), "router_key": str(d / "router.key")}


def acl(vehicles: list[str], prefix: str = "etgoa", sensing: bool = True) -> dict:
    rules, subjects, policies = [], [{"id": GCS_USER, "usernames": [GCS_USER]}], []
    for v in vehicles:
        rules += [{"id": f"{v} publishes", "permission": "allow", "flows": ["ingress"], "messages": VEHICLE_IN,
                   "key_exprs": [f"{prefix}/{v}/**"]},
                  # what reaches the companion: queries and who subscribes; ground stations subscribe to
                  # `etgoa/*/**`, which `etgoa/V/**` does not include, so this rule names the whole tree
                  {"id": f"{v} is asked", "permission": "allow", "flows": ["egress"], "messages": VEHICLE_OUT,
                   "key_exprs": [f"{prefix}/**"]}]
        if sensing:  # --sensing zenoh: the companion subscribes to its detections and is sent them
            rules.append({"id": f"{v} senses", "permission": "allow", "flows": ["ingress", "egress"],
                          "messages": ["declare_subscriber", "put"], "key_exprs": [f"{prefix}/{v}/detections"]})
        subjects.append({"id": v, "usernames": [v]})
        policies.append({"rules": [f"{v} publishes", f"{v} is asked"] + ([f"{v} senses"] if sensing else []),
                         "subjects": [v]})
    rules += [{"id": "gcs reads", "permission": "allow", "flows": ["ingress"], "messages": GCS_IN,
               "key_exprs": [f"{prefix}/**"]},
              {"id": "gcs is told", "permission": "allow", "flows": ["egress"], "messages": GCS_OUT,
               "key_exprs": [f"{prefix}/**"]}]
    policies.append({"rules": ["gcs reads", "gcs is told"], "subjects": [GCS_USER]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def write_deployment(d: Path, endpoint: str, vehicles: list[str], passwords: dict[str, str]) -> dict:
    """Write router.json5 and one <user>.json5 per user; returns {name: path} (and the certs)."""
    certs = make_certificates(d)
    (d / "users.txt").write_text("".join(f"{u}:{p}\n" for u, p in passwords.items()))
    router = {"mode": "router", "listen": {"endpoints": [endpoint]},
              "scouting": {"multicast": {"enabled": False}},
              "transport": {"link": {"protocols": ["tls"],
                                     "tls": {"listen_certificate": certs["router_cert"],
                                             "listen_private_key": certs["router_key"]}},
                            "auth": {"usrpwd": {"dictionary_file": str(d / "users.txt")}}},
              "access_control": acl(vehicles)}
    paths = {"router": d / "router.json5"}
    paths["router"].write_text(json.dumps(router, indent=2))
    for user, password in passwords.items():
        paths[user] = d / f"{user}.json5"
        paths[user].write_text(json.dumps(client(endpoint, certs["ca"], user, password), indent=2))
    return {k: str(v) for k, v in paths.items()} | certs


def client(endpoint: str, ca: str, user: str | None, password: str | None) -> dict:
    auth = {"usrpwd": {"user": user, "password": password}} if user else {}
    return {"mode": "client", "connect": {"endpoints": [endpoint]},
            "scouting": {"multicast": {"enabled": False}},
            "transport": {"link": {"tls": {"root_ca_certificate": ca}}, "auth": auth}}
