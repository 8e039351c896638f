"""The companion's signed link: forged autopilot frames freeze nothing, unsigned heartbeats keep no dead vehicle alive."""
import pytest

from companion.vehicle_link import VehicleLink
from tests.support import DEMO
from tests.support.mavlink_attack import Attacker, every_stream, heartbeat, unsigned
from tests.support.sitl import KEY_HEX

pytestmark = pytest.mark.integration
KEY = bytes.fromhex(KEY_HEX)


def beats_after(link, since: float, n: int = 2) -> int:
    """Poll until `n` more autopilot heartbeats were taken (each moves last_heartbeat)."""
    seen, last = 0, since
    for _ in range(200):
        link.poll(0.05)
        if link.vehicle.last_heartbeat != last:
            seen, last = seen + 1, link.vehicle.last_heartbeat
            if seen >= n:
                break
    return seen


def test_forged_and_unsigned_autopilot_frames_change_nothing(sitl, capsys):
    s = sitl(DEMO, "--signing-key", KEY_HEX, key=KEY, ready=False)
    port = s.companion.port
    s.companion.close()  # the companion's own link takes the port the SITL sends its onboard stream to
    link = VehicleLink(f"udpin:127.0.0.1:{port}", signing_key=KEY)
    attacker = Attacker()
    try:
        # the autopilot's identity (1, 1) on every link id at 2^48-1, before its first genuine frame
        attacker.send(every_stream(heartbeat(), 1, 1), ("127.0.0.1", port))
        assert link.wait_autopilot(10) == 1
        assert beats_after(link, link.vehicle.last_heartbeat) == 2
        vehicle_addr = link.link.peer
        assert link.link.stats.rx_rejected == 256

        s.stop()  # the vehicle dies; unsigned heartbeats in its name must not hide that
        link.poll(0.3)
        last = link.vehicle.last_heartbeat
        spoof = [unsigned(heartbeat(armed=True), 1, 1) for _ in range(30)]
        attacker.send(spoof, ("127.0.0.1", port))
        for _ in range(5):
            link.poll(0.05)
        assert link.vehicle.last_heartbeat == last and not link.vehicle.armed
        assert link.link.peer == vehicle_addr  # and they do not take the companion's replies
        assert link.link.stats.rx_rejected == 256 + 30
        told = [l for l in capsys.readouterr().err.splitlines() if "Signing: rejected" in l]
        assert 1 <= len(told) <= 3  # reported, but at most every 5 s, not once per frame
    finally:
        link.close()
        attacker.close()
