"""Where a received frame goes: on to other links as routing says, and, when it is for
the vehicle, to the handler of the service that owns its type.

Only an authentic record (etgoa_msgs.mavlink.received) teaches a route: a frame the link
could not vouch for (an unsigned RADIO_STATUS on a signed link) must not steer replies to
its claimed sender. It is still forwarded and handed to its service (none acts on
RADIO_STATUS); signing refuses every other unsigned frame before it gets here.

Handlers take (msg, peer) and return (msg, to) pairs to send, so one hostile field costs
that message alone: whatever a handler raises is counted and logged, never raised into
the loop.
"""
from __future__ import annotations

from etgoa_msgs.mavlink.received import Received
from sitl_sim.services.mission import Peer


class Dispatcher:
    def __init__(self, routes, links: list, handlers: dict, outbox, *, own: tuple[int, int], fault):
        self.routes = routes
        self.links = links
        self.handlers = handlers  # message type -> handler(msg, peer) -> [(msg, to)]
        self.outbox = outbox
        self.own = own  # (sysid, compid): our own frames looped back are not commands to us
        self.fault = fault

    def handle(self, rec: Received, link) -> None:
        msg = rec.msg
        if rec.authentic:
            self.routes.learn(msg, link)
        local, forward = self.routes.decide(msg, link, self.links)
        if forward:
            raw = msg.get_msgbuf()  # forwarded unchanged, signature included
            for other in forward:
                other.send_frame(raw)
        if not local or (msg.get_srcSystem(), msg.get_srcComponent()) == self.own:
            return
        handler = self.handlers.get(msg.get_type())
        if handler is None:
            return
        peer = Peer(link, msg.get_srcSystem(), msg.get_srcComponent())
        try:
            self.outbox.send_all(handler(msg, peer))
        except Exception as e:  # hostile field values must not take the vehicle down
            self.fault(f"error handling {msg.get_type()}: {e!r}")
