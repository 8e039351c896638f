"""Where everything the vehicle sends leaves from: one peer's link, one link, or every link.

The services return what to send as (message, to) pairs instead of owning sockets, so they
stay testable by feeding messages in; this is the one place those pairs meet the links.
STATUSTEXT goes through here too because its chunk ids must be unique across all senders
of one vehicle.
"""
from __future__ import annotations

from etgoa_msgs.mavlink.statustext import statustext
from sitl_sim.services.mission import Peer


class Outbox:
    def __init__(self, links: list, log):
        self.links = links
        self.log = log
        self._text_id = 0

    def send(self, msg, to=None) -> None:
        """to: None = every link, a Peer = its link, a link = that link."""
        if isinstance(to, Peer):
            to = to.link
        for link in (self.links if to is None else (to,)):
            link.send(msg)

    def send_all(self, pairs) -> None:
        for msg, to in pairs:
            self.send(msg, to)

    def text(self, severity: int, text: str) -> None:
        self._text_id = self._text_id % 65535 + 1
        for m in statustext(severity, text, self._text_id):
            self.send(m)
        self.log(text)
