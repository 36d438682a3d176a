"""What a run returns (:class:`RunResult`) and how it is asked to stop (:class:`StopRequest`)."""
from __future__ import annotations

import signal
import threading
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ['LAG_TOLERANCE', 'RunResult', 'StopRequest', 'stop_reason']

# s of wall time a free-running step may come late before the run counts as behind its pace:
# the plant's default watchdog_timeout, the lag at which a command already counts as stale.
LAG_TOLERANCE = 0.05


class StopRequest(threading.Event):
    """An event a signal handler (or any thread) sets to stop a run between steps;
    ``signum`` is the signal that asked, if one did."""

    signum: int | None = None

    def request(self, signum: int) -> None:
        """Ask the run to stop, on behalf of signal ``signum``."""
        if self.signum is None:
            self.signum = signum
        self.set()

    @property
    def name(self) -> str:
        """The signal's name (``'SIGINT'``), or ``'a signal'``."""
        return signal.Signals(self.signum).name if self.signum else 'a signal'


def stop_reason(stop_event) -> str:
    """The failure line of a run stopped by ``stop_event``."""
    name = stop_event.name if isinstance(stop_event, StopRequest) else 'a signal'
    return f'stopped by a signal ({name})'


@dataclass
class RunResult:
    """The outcome of one run of the suite.

    Attributes:
        steps: lockstep steps integrated (t_0 .. t_steps).
        sim_time: simulated seconds run (steps * dt).
        wall_time: wall-clock seconds from the first step to the last.
        bag: the bag folder, or None when nothing was recorded.
        domain_id: the ROS domain the run used.
        failure: one line saying why the run failed, or None.
        plant: the plant's own summary (steps, rejected messages, watchdog steps, q, qd...).
        counts: messages recorded per topic (in-process runs).
        signal: the signal that stopped the run, if one did.
        recovered: how the bag was rebuilt after its recorder died, if it was.
        rms_tracking_error: RMS of |p~ - p| over the run (m), from the bag; None without one.
    """

    steps: int
    sim_time: float
    wall_time: float
    bag: Path | None
    domain_id: int
    failure: str | None = None
    plant: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    signal: int | None = None
    recovered: str | None = None
    rms_tracking_error: float | None = None

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second (nan before any step)."""
        return self.sim_time / self.wall_time if self.wall_time > 0 else float('nan')

    @property
    def behind(self) -> bool:
        """Free-running: whether the run fell behind the pace it was asked for (a step
        more than LAG_TOLERANCE s late at worst)."""
        return bool(self.plant.get('real_time_factor')) and self.plant.get('worst_lag', 0.0) > LAG_TOLERANCE

    @property
    def ok(self) -> bool:
        """Whether the run completed: no failure and no stop signal."""
        return self.failure is None and self.signal is None

    def summary(self) -> dict:
        """The summary figures as plain JSON-able values (``robot-2r-sim --json``)."""
        return {
            'steps': self.steps, 'sim_time': self.sim_time, 'wall_time': self.wall_time,
            'real_time_factor': self.real_time_factor, 'bag': str(self.bag) if self.bag else None,
            'rms_tracking_error': self.rms_tracking_error, 'domain_id': self.domain_id,
            'rejected': self.plant.get('rejected', {}),
            'saturated_steps': self.plant.get('saturated_steps', 0),
            'watchdog_steps': self.plant.get('watchdog_steps', 0),
            'held_steps': self.plant.get('held_steps', 0),
            'real_time_asked': self.plant.get('real_time_factor') or None,
            'pace_asked_last': self.plant.get('pace_asked') if self.plant.get('pace_changes') else None,
            'worst_lag_s': self.plant.get('worst_lag') if self.plant.get('real_time_factor') else None,
            'behind': self.behind,
            'strangers': self.plant.get('strangers', 0), 'failure': self.failure,
            'signal': signal.Signals(self.signal).name if self.signal else None,
            'bag_recovered': self.recovered,
            'q': self.plant.get('q'), 'qd': self.plant.get('qd'),
        }
