"""What a link hands on for each frame it took in: the message, and what the link knows about it.

A link never writes onto the pymavlink message: the message is what the sender said, the
record is what this end of the link can vouch for. Consumers read the verdict from the
record, so a message that did not come through a link has no verdict to default to.
"""
from __future__ import annotations

from dataclasses import dataclass

from etgoa_msgs.mavlink.etgoa import MAVLink_message


@dataclass(frozen=True)
class Received:
    """One received frame, as its link judged it.

    msg       the decoded pymavlink message (CRC checked, id known to the dialect)
    authentic the link's signing policy vouches for the sender:
              - on a link with signing configured (etgoa_msgs.mavlink.signing.enable), True
                only when the frame's signature verified against the key and its timestamp
                was newer than its stream's (MAVLink 2 signing, "accepting" rules). A frame
                the policy lets through unsigned (RADIO_STATUS, which a radio cannot sign)
                is handed on, but is not authentic.
              - on a link without signing, True for every frame: such a link accepts unsigned
                traffic by policy (MAVLink 1, and MAVLink 2 without a key, carry no proof), so
                a CRC-valid frame is as authentic as that link can make it.
              Whatever steers the link (its reply address, routes, liveness) may only follow
              authentic frames.
    signed    the frame carried a signature this link verified (so False on a link without
              signing, whatever the frame's incompat flags claim: an unchecked signature proves
              nothing)
    link_id   the verified signature's link id, None when `signed` is False
    arrived   time.perf_counter() when the transport read the bytes that completed the frame
    """

    msg: MAVLink_message
    authentic: bool
    signed: bool = False
    link_id: int | None = None
    arrived: float = 0.0
