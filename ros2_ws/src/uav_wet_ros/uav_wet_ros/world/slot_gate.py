"""When a world's slot ends, and how long the slots took: the timing rules of ``world_sim``.

* ``lockstep``: a slot ends once every UAV that can still answer has answered (a UAV whose
  command topic has no publisher, a stopped agent, cannot), or when ``slot_timeout`` s have
  passed. The first slot is the start-up handshake: it ends when every UAV has answered and, if
  asked, a controller listens, or after ``startup_timeout`` s.
* ``realtime``: a slot every 1 / ``rate`` s (the node's timer); only the first slot waits for the
  handshake, at most ``startup_timeout`` s.

No DDS here: the node feeds the facts (the clock, the UAVs still missing, who has a publisher,
whether a controller listens) and acts on the answers; tested on its own.
"""
from __future__ import annotations

from collections.abc import Callable, Collection

from uav_wet_ros import node

MODES = ('lockstep', 'realtime')


class SlotGate:
    def __init__(self, mode: str, startup_timeout: float, slot_timeout: float,
                 wait_for_controller: bool = False, keep: int = 100_000):
        if mode not in MODES:
            raise ValueError(f'mode {mode!r} is not allowed; allowed: {", ".join(MODES)}')
        self.mode = mode
        self.startup_timeout = startup_timeout
        self.slot_timeout = slot_timeout
        self.wait_for_controller = wait_for_controller
        self.startup = True  # the first slot of the world's life
        self.opened: float | None = None  # when the slot in progress began
        self._timed = False
        self.periods = node.Durations(keep)  # the latest slots' durations, s

    @property
    def limit(self) -> float:
        """How long the slot in progress may wait, s."""
        return self.startup_timeout if self.startup else self.slot_timeout

    def open(self, now: float) -> None:
        """A slot begins; the one before it (unless it was the start-up slot) is timed."""
        if self._timed:
            self.periods.append(now - self.opened)
        self._timed = not self.startup
        self.opened = now

    def ready_to_start(self, waiting: Collection[int], controller: Callable[[], bool]) -> bool:
        """The start-up handshake is complete: no UAV missing and, if asked, a controller."""
        return not waiting and (not self.wait_for_controller or controller())

    def answered(self, waiting: Collection[int], can_answer: Callable[[int], bool],
                 controller: Callable[[], bool]) -> bool:
        """Lockstep: the slot may end now (called on each command and on graph polls);
        ``can_answer(k)``: UAV k's command topic has a publisher."""
        if self.startup:
            return self.ready_to_start(waiting, controller)
        return not any(can_answer(k) for k in waiting)

    def timed_out(self, now: float) -> bool:
        """Lockstep deadline timer: the slot has waited its limit (a timer that became ready
        just before the slot advanced may still be dispatched: 0.9 of the limit is the test)."""
        return now - self.opened >= 0.9 * self.limit

    def tick(self, now: float, waiting: Collection[int], controller: Callable[[], bool]) -> bool:
        """Realtime timer: the slot ends, unless the start-up handshake is still incomplete
        within ``startup_timeout``."""
        return (not self.startup or self.ready_to_start(waiting, controller)
                or now - self.opened >= self.startup_timeout)

    def close(self, now: float) -> tuple[float, bool]:
        """The slot ends: (how long it waited, whether it was the start-up slot)."""
        first, self.startup = self.startup, False
        return now - self.opened, first

    def stats(self) -> dict:
        """Slots timed, slots/s and slot-time percentiles (the start-up slot excluded)."""
        periods = self.periods
        return {'slots_timed': len(periods),
                'slots_per_s': len(periods) / periods.total() if len(periods) else None,
                'slot_time': node.percentiles_ms(periods)}
