"""How far the operator lets the companion act on the vehicle, and when it yields to them.

Three authorities (`--authority`, docs/vehicles.md):

- `advise`: it assesses and reports (confidence, the goal it would choose, why) and never
  uploads, sets a mode or arms.
- `propose`: each goal it would drive to is announced and waits for the operator's
  acknowledgement (ACCEPT_COMMAND below); once accepted it acts as `command` does for that goal.
- `command`: it makes its goal the vehicle's mission, sets the driving mode and arms (if
  arming is allowed): the behaviour of every experiment.

Whatever the authority, the operator outranks it. Once the companion has made the vehicle
drive, a mode someone else set, a disarm or a mission someone else uploaded makes it stand
down: nothing more goes to the vehicle until the operator says so again, by putting the
vehicle back in the driving mode (armed) or by the acknowledgement. A stand-down is judged
only from heartbeats heard after the companion's own commands were acknowledged, and not on a
frame that ends the episode: a finished mission, a broken rover and the last step make the
vehicle hold by itself.

The acknowledgement is COMMAND_LONG MAV_CMD_USER_1 (31010) to the companion (target system
the vehicle's, target component the companion's id): param1 = the goal's number in the spec
(1 = its first goal), or 0 for "the goal you propose". The etgoa dialect defines no command of
its own, and USER_1 is reserved for exactly such a use. It is answered with COMMAND_ACK:
ACCEPTED, DENIED (another goal than the one proposed, or `advise`), TEMPORARILY_REJECTED
(nothing is waiting for an answer).

Pure logic: the caller passes the vehicle's state and the time in.
"""
from __future__ import annotations

from dataclasses import dataclass

from etgoa_msgs.mavlink import etgoa as mav

ADVISE, PROPOSE, COMMAND = "advise", "propose", "command"
AUTHORITIES = (ADVISE, PROPOSE, COMMAND)
ACCEPT_COMMAND = mav.MAV_CMD_USER_1


@dataclass(frozen=True)
class VehicleView:
    """What the vehicle's latest heartbeat said, and when it was heard (link clock)."""

    heard: float
    armed: bool
    driving: bool  # in the mode the companion drives with (AUTO for missions, GUIDED for reposition)
    mode: str


class Authority:
    def __init__(self, kind: str = COMMAND, may_arm: bool = True):
        if kind not in AUTHORITIES:
            raise ValueError(f"authority {kind!r}: one of {', '.join(AUTHORITIES)}")
        self.kind = kind
        self.may_arm = may_arm
        self.standing_down: str | None = None  # why the companion yielded, while it does
        self.stood_down_at = 0.0
        self.left_driving = False  # since the stand-down the vehicle was seen out of the driving state
        self.proposed: int | None = None  # propose: the goal announced, waiting for the operator
        self.accepted: int | None = None  # the operator's yes to a goal, not yet on the vehicle
        self.resume_asked = False  # the operator's acknowledgement ended a stand-down
        self.advised: int | None = None  # advise: the goal last reported as the one it would choose
        self.engaged_at: float | None = None  # when the companion last made the vehicle drive
        self.seen_driving = False  # ... and a heartbeat since showed it driving
        self.seen_armed = False  # ... and armed

    # ---- what the companion may do now
    def may_send(self, goal: int) -> bool:
        """May `goal` be made the vehicle's mission now?"""
        if self.standing_down is not None:
            return False
        if self.kind == COMMAND:
            return True
        return self.kind == PROPOSE and self.accepted == goal

    def may_drive(self) -> bool:
        """May the companion set the driving mode (and arm, if allowed) now?"""
        if self.standing_down is not None:
            return False
        return self.kind == COMMAND or (self.kind == PROPOSE and self.engaged_at is not None)

    def wants_proposal(self, goal: int) -> bool:
        """propose: is `goal` a new proposal (not the one already waiting)?"""
        return self.kind == PROPOSE and self.standing_down is None and self.proposed != goal

    def wants_advice(self, goal: int) -> bool:
        return self.kind == ADVISE and self.advised != goal

    # ---- what the companion did
    def propose(self, goal: int) -> None:
        self.proposed, self.accepted = goal, None

    def advise(self, goal: int) -> None:
        self.advised = goal

    def sent(self, goal: int) -> None:
        """`goal` is now the vehicle's mission, by our upload."""
        if self.accepted == goal:
            self.accepted = None
        if self.proposed == goal:
            self.proposed = None

    def engaged(self, now: float) -> None:
        """The vehicle was told to drive (its commands acknowledged at `now`): from the next heartbeat
        on, a mode or arming the companion did not set is the operator's."""
        self.engaged_at = now
        self.seen_driving = self.seen_armed = False
        self.resume_asked = False

    def new_episode(self) -> None:
        """A restart the vehicle proved: a new episode, started as the first one was. A reboot leaves
        the vehicle disarmed in HOLD, which looks like the operator's hand; it is not (so a stand-down
        ends here too), and what was proposed or driven belongs to the old episode."""
        self.proposed = self.accepted = self.advised = None
        self.standing_down, self.resume_asked = None, False
        self.engaged_at = None

    # ---- the operator
    def check(self, v: VehicleView) -> str | None:
        """Judge the latest heartbeat: the reason to stand down now, else None."""
        if self.standing_down is not None or self.engaged_at is None or v.heard <= self.engaged_at:
            return None
        self.seen_driving = self.seen_driving or v.driving
        self.seen_armed = self.seen_armed or v.armed
        if self.seen_driving and not v.driving:
            return self.stand_down(f"mode {v.mode} set by the operator", v.heard)
        if self.seen_armed and not v.armed:
            return self.stand_down("disarmed by the operator", v.heard)
        return None

    def stand_down(self, reason: str, now: float) -> str:
        self.standing_down, self.stood_down_at = reason, now
        self.left_driving = False
        self.proposed = self.accepted = None
        return reason

    def operator_resumed(self, v: VehicleView) -> bool:
        """While standing down: has the operator put the vehicle back in the driving mode, armed, after
        it was out of it (True: the stand-down is over)? The acknowledgement ends it in `accept`."""
        if self.standing_down is None or v.heard <= self.stood_down_at:
            return False
        if not (v.driving and v.armed):
            self.left_driving = True
            return False
        if not self.left_driving:
            return False  # still as it was when we yielded (a mission replaced in AUTO): only the ack resumes
        self.standing_down = None
        self.resume_asked = self.kind == COMMAND  # command: make it drive our goal again
        if self.kind == PROPOSE:
            self.engaged(v.heard)  # it drives what is on it; our next goal is proposed again
        return True

    @property
    def takeover_due(self) -> bool:
        """The operator said yes (a proposal, or a resume): the companion must make the vehicle drive."""
        return self.standing_down is None and (self.resume_asked or self.accepted is not None)

    def accept(self, param1: float, chosen: int | None, goals: int) -> int:
        """MAV_CMD_USER_1 from the operator: the MAV_RESULT to answer (accepted: `accepted` or
        `resume_asked` says what to do). `chosen`: the goal the core chooses now."""
        if self.kind == ADVISE:
            return mav.MAV_RESULT_DENIED
        if param1 != param1 or not 0 <= param1 <= goals or param1 != int(param1):  # NaN, out of range, fractional
            return mav.MAV_RESULT_DENIED
        named = int(param1) - 1 if param1 else None
        if self.standing_down is not None:
            if chosen is None or named not in (None, chosen):
                return mav.MAV_RESULT_DENIED
            self.standing_down = None
            self.resume_asked = True
            self.accepted = chosen if self.kind == PROPOSE else None
            return mav.MAV_RESULT_ACCEPTED
        if self.kind != PROPOSE or self.proposed is None:
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        if named not in (None, self.proposed):
            return mav.MAV_RESULT_DENIED
        self.accepted = self.proposed
        return mav.MAV_RESULT_ACCEPTED
