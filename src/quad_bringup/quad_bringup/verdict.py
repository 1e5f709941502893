"""The one-line verdict every ``./quad fly`` ends with: the mission flown, or aborted (why, when, how many
fallbacks), and the exit code that goes with it (0 flown, 1 aborted, 3 take-off refused by the pre-flight
checklist). Pure Python: fed with the supervisor's states (the rate_controller's ControllerStatus, or the
vehicle's failsafe reports) and the sequencer's own events."""
from __future__ import annotations

from dataclasses import dataclass, field

#: ControllerStatus.state -> name (quad_interfaces/msg/ControllerStatus)
STATUS_NAMES = {0: "DISARMED", 1: "ARMED", 2: "FALLBACK_HOVER", 3: "DESCENT", 4: "LANDED"}
EXIT_FLOWN, EXIT_ABORTED, EXIT_REFUSED = 0, 1, 3


@dataclass
class FlightVerdict:
    mission: str = ""
    fallbacks: int = 0
    first_fallback: tuple | None = None     # (t, reason)
    aborted: tuple | None = None            # (t, reason, phase)
    refused: str | None = None              # pre-flight checklist failures
    done: bool = False                      # the sequencer reached the end of the mission and landed
    rmse_m: float | None = None             # the mission's tracking RMSE, when known (shown in the line)
    _state: str = "DISARMED"
    _armed_once: bool = False
    events: list = field(default_factory=list)

    def on_state(self, t: float, state: str, reason: str = "") -> None:
        """A supervisor state (names as ``STATUS_NAMES``); entering FALLBACK_HOVER is a fallback."""
        if state == self._state:
            return
        prev, self._state = self._state, state
        if state == "ARMED":
            self._armed_once = True
        if state == "FALLBACK_HOVER" or (state == "DESCENT" and prev == "ARMED"):
            self.fallbacks += 1
            if self.first_fallback is None:
                self.first_fallback = (float(t), reason)
        self.events.append((round(float(t), 3), prev, state, reason))

    def on_status_msg(self, t: float, state_code: int, message: str) -> None:
        self.on_state(t, STATUS_NAMES.get(int(state_code), f"STATE_{int(state_code)}"), message)

    def abort(self, t: float, reason: str, phase: str = "") -> None:
        if self.aborted is None:
            self.aborted = (float(t), reason, phase)

    def refuse(self, failing: list) -> None:
        self.refused = "; ".join(failing)

    @property
    def flown(self) -> bool:
        return self.done and self.aborted is None and self.refused is None and self.fallbacks == 0

    @property
    def exit_code(self) -> int:
        if self.refused is not None:
            return EXIT_REFUSED
        return EXIT_FLOWN if self.flown else EXIT_ABORTED

    def line(self) -> str:
        m = f"mission {self.mission}" if self.mission else "mission"
        if self.refused is not None:
            return f"verdict: NOT FLOWN - take-off refused by the pre-flight checklist: {self.refused}"
        if self.flown:
            rm = f" (tracking RMSE {self.rmse_m * 100:.2f} cm)" if self.rmse_m is not None else ""
            return f"verdict: FLOWN - {m} flown and landed{rm}, 0 fallbacks"
        parts = []
        if self.first_fallback is not None:
            t, why = self.first_fallback
            parts.append(f"supervisor fell back at t={t:.2f} s: {why or 'no reason given'}")
        if self.aborted is not None:
            t, why, phase = self.aborted
            parts.append(f"aborted at t={t:.2f} s{f' in {phase}' if phase else ''}: {why}")
        elif not self.done:
            parts.append("the sequencer did not reach the end of the mission")
        return f"verdict: ABORTED - {m} not flown as planned; " + "; ".join(parts) + \
            f"; {self.fallbacks} fallback{'s' if self.fallbacks != 1 else ''}"

    def as_dict(self) -> dict:
        return {"flown": self.flown, "exit_code": self.exit_code, "line": self.line(), "fallbacks": self.fallbacks,
                "first_fallback": self.first_fallback, "aborted": self.aborted, "refused": self.refused,
                "events": self.events}
