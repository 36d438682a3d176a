"""The tuning tests' spec: short contact_wall runs (0.3 s) with the wall in the arm's way, so
that every trial presses it (peak forces of about 100 to 1300 N) and a force limit splits
the trials into feasible and infeasible ones."""
from __future__ import annotations

import copy

DURATION = 0.3
SPEC = {
    'scenario': 'contact_wall',
    'duration': DURATION,
    'fixed': {'contact_emulator.point': [0.5, 0.0]},
    'search': {
        'impedance_controller.stiffness': {'diagonal': [100.0, 3000.0], 'log': True},
        'impedance_controller.damping': {'diagonal': [5.0, 200.0]},
    },
    'objectives': [{'minimize': 'tracking.rms_m'}],
    'trials': 5,
    'seed': 1,
}
# The run's own figures, which differ run to run; every other column must be equal.
TIMING = ('wall_time_s', 'real_time_factor', 'worker', 'task_time_s', 'bag')


def spec(**changes) -> dict:
    out = copy.deepcopy(SPEC)
    for key, value in changes.items():
        if value is None:
            out.pop(key, None)
        else:
            out[key] = value
    return out


def same(a: dict, b: dict) -> list[str]:
    """The differences between two rows, TIMING columns aside."""
    return [f'{k}: {a.get(k)!r} != {b.get(k)!r}' for k in sorted((set(a) | set(b)) - set(TIMING))
            if a.get(k) != b.get(k)]
