"""One rover of a fleet: a SITL and its companion, started episode after episode, and what each ended as.

`etgoa fleet` (etgoa/commands/fleet.py) holds N of these behind one zenoh router. Rover k of
N is MAVLink system k, vehicle id `rover<k>`, with ports of its own; its episode j (from 0)
runs seed `base + (k - 1) + j * N`, so no two episodes of the fleet share a world and each can
be compared with the same seed run alone (`solo_outcome`).

Ports: a port handed out by `free_port` is free only until someone binds it, and a fleet starts
dozens of processes at once, each binding ports of its own (a SITL's outgoing sockets take any
free one). So an episode's SITL starts only once its companion holds its port (read from
/proc/net/udp), ports are never handed to two rovers at once, and the SITLs' GCS streams go to
a socket the fleet holds open for the whole run, never to a port that is merely unbound (a
companion of a later episode could be given it, and would hear every rover).
"""
from __future__ import annotations

import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from etgoa_msgs.ports import free_port
from etgoa.processes import stop

MAX_ROVERS = 250  # MAVLink system ids 1..250 (255 is the usual ground station, 0 is broadcast)
OUTCOME = re.compile(r"^outcome: (\w+)(?: at (\S+))? after step (\d+), (\d+) assessments?")


_handed: set[int] = set()  # onboard ports of episodes running now


def udp_bound(port: int, host: str = "127.0.0.1") -> bool:
    """Is some process listening on UDP `host:port`? (from /proc/net/udp: no bind of our own to race it)"""
    want = f"{''.join(f'{int(b):02X}' for b in reversed(host.split('.')))}:{port:04X}"
    try:
        rows = Path("/proc/net/udp").read_text().splitlines()[1:]
    except OSError:
        return True  # not Linux: start the SITL at once, as before
    return any(row.split()[1] == want for row in rows if len(row.split()) > 1)


def _onboard_port() -> int:
    while True:
        port = free_port()
        if port not in _handed:
            _handed.add(port)
            return port


def seed_of(base: int, rover: int, episode: int, rovers: int) -> int:
    """The seed of `rover`'s (1-based) `episode` (0-based) in a fleet of `rovers`."""
    return base + (rover - 1) + episode * rovers


def parse_outcome(line: str) -> dict | None:
    """{"outcome", "goal", "step", "assessments"} from the companion's `outcome:` line, else None."""
    m = OUTCOME.match(line or "")
    if m is None:
        return None
    outcome, goal, step, n = m.groups()
    return {"outcome": outcome, "goal": goal, "step": int(step), "assessments": int(n)}


def solo_outcome(spec, policies, seed: int, strategy: str = "etgoa") -> dict:
    """What the same episode gives alone, in-process (what a lockstep rover must match)."""
    from etgoa.experiments.inprocess_episode import run_episode

    r = run_episode(spec, policies, strategy, seed).summary()
    outcome = "delivered" if r["delivered"] else "broken" if r["broken"] else "not_delivered"  # the companion's words
    return {"outcome": outcome, "goal": r["goal"], "step": r["steps"], "assessments": r["assessments"]}


@dataclass
class Settings:
    """What every rover of the fleet shares."""
    spec: str
    out: Path
    zenoh: str  # the router's endpoint
    rovers: int
    seed: int = 0
    speedup: float = 1.0
    lockstep: bool = True
    strategy: str | None = None
    gcs: str | None = None  # every SITL's GCS stream to this one address (told apart by system id)
    episodes: int = 1  # per rover; 0: until stopped


@dataclass
class Rover:
    index: int  # 1-based: the system id and the vehicle id's number
    settings: Settings
    episode: int = -1  # the one running (or last run)
    procs: dict = field(default_factory=dict)
    started: float = 0.0
    done: list = field(default_factory=list)  # one dict per finished episode

    @property
    def vehicle(self) -> str:
        return f"rover{self.index}"

    @property
    def seed(self) -> int:
        return seed_of(self.settings.seed, self.index, self.episode, self.settings.rovers)

    def folder(self) -> Path:
        return self.settings.out / self.vehicle / f"episode{self.episode + 1}"

    def more(self) -> bool:
        """Is another episode due after the current one?"""
        return self.settings.episodes == 0 or self.episode + 1 < self.settings.episodes

    def start(self, env: dict) -> None:
        """Start the next episode's companion; `poll` starts its SITL once the companion listens."""
        s = self.settings
        self.episode += 1
        folder = self.folder()
        folder.mkdir(parents=True, exist_ok=True)
        py = [sys.executable, "-m", "etgoa.cli"]
        self.onboard = onboard = _onboard_port()
        strategy = ["--strategy", s.strategy] if s.strategy else []
        companion = py + ["companion", s.spec, "--connect", f"udpin:127.0.0.1:{onboard}", "--seed", str(self.seed),
                          "--vehicle-id", self.vehicle, "--zenoh-mode", "client", "--zenoh-connect", s.zenoh,
                          "--log", str(folder / "assessments.jsonl"), "--quiet"] + strategy
        sitl = py + ["sitl", s.spec, "--companion", f"udpout:127.0.0.1:{onboard}",
                     "--gcs", s.gcs or f"udpout:127.0.0.1:{free_port()}", "--sysid", str(self.index),
                     "--seed", str(self.seed), "--speedup", f"{s.speedup:g}", "--tlog", str(folder / "sitl.tlog")]
        sitl += ["--lockstep"] if s.lockstep else []
        self.logs = [open(folder / "companion.log", "w"), open(folder / "sitl.log", "w")]
        self.procs = {"companion": subprocess.Popen(companion, env=env, stdout=self.logs[0], stderr=subprocess.STDOUT)}
        self._sitl = (sitl, env)
        self.started = time.monotonic()

    def poll(self) -> bool:
        """Start the SITL once the companion listens; True while the companion runs."""
        if not self.procs or self.procs["companion"].poll() is not None:
            return False
        if "sitl" not in self.procs and udp_bound(self.onboard):
            cmd, env = self._sitl
            self.procs["sitl"] = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=self.logs[1])
        return True

    def finish(self, timed_out: bool = False) -> dict:
        """Stop the episode's processes and note how it ended (the companion's outcome line)."""
        self.stop()
        text = (self.folder() / "companion.log").read_text(errors="replace")
        line = next((ln for ln in text.splitlines() if ln.startswith("outcome:")), None)
        record = {"vehicle": self.vehicle, "sysid": self.index, "episode": self.episode + 1, "seed": self.seed,
                  "wall_s": round(time.monotonic() - self.started, 1), "line": line,
                  "result": parse_outcome(line) if line else None, "timed_out": timed_out}
        self.done.append(record)
        self.procs = {}
        return record

    def stop(self, grace_s: float = 3.0) -> None:
        for name in ("sitl", "companion"):  # the vehicle first: the companion then ends its episode
            stop(self.procs.get(name), grace_s=grace_s)
        for f in getattr(self, "logs", []):
            f.close()
        self.logs = []
        _handed.discard(getattr(self, "onboard", None))

    def pids(self) -> dict:
        return {name: p.pid for name, p in self.procs.items() if p.poll() is None}
