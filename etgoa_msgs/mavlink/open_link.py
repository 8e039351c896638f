"""The link for a URL: the one module that knows every transport.

It sits above them (links: the shared base and UDP; stream_links: TCP and serial), so that no
transport module needs to import another one back: the import graph stays acyclic.
"""
from __future__ import annotations

from collections.abc import Callable

from etgoa_msgs.mavlink.links import Endpoint, Link, UdpLink, parse_url
from etgoa_msgs.mavlink.stream_links import SerialLink, TcpClientLink, TcpServerLink

TRANSPORTS: dict[str, type[Link]] = {"udpin": UdpLink, "udpout": UdpLink, "tcp": TcpClientLink,
                                     "tcpin": TcpServerLink, "serial": SerialLink}


def open_link(name: str, endpoint: Endpoint | str, sysid: int, compid: int = 1,
              on_frame: Callable[[str, bytes], None] | None = None) -> Link:
    """The link for `endpoint` (an Endpoint or any spelling links.parse_url takes); LinkOpenError when it cannot be opened."""
    ep = parse_url(endpoint) if isinstance(endpoint, str) else endpoint
    return TRANSPORTS[ep.mode](name, ep, sysid, compid, on_frame=on_frame)
