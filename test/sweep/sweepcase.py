"""The sweep tests' shared spec: a 2 x 2 grid of short contact_wall runs (0.4 s each)."""
from __future__ import annotations

DURATION = 0.4
SPEC = {
    'scenario': 'contact_wall',
    'duration': DURATION,
    'grid': {
        'impedance_controller.stiffness': [[300.0, 0.0, 0.0, 300.0], [900.0, 0.0, 0.0, 900.0]],
        'contact_emulator.point': [[-0.2, 0.0], [0.5, 0.0]],   # the wall far, and in the arm's way
    },
}
# The run's own figures, which differ run to run; every other column must be equal.
TIMING = ('wall_time_s', 'real_time_factor', 'worker', 'task_time_s', 'bag')


def same_rows(a: list[dict], b: list[dict]) -> list[str]:
    """The differences between two lists of rows, TIMING columns aside."""
    diffs = []
    if [r['point'] for r in a] != [r['point'] for r in b]:
        return [f'points {[r["point"] for r in a]} != {[r["point"] for r in b]}']
    for ra, rb in zip(a, b):
        for key in sorted((set(ra) | set(rb)) - set(TIMING)):
            if ra.get(key) != rb.get(key):
                diffs.append(f'{ra["point"]} {key}: {ra.get(key)!r} != {rb.get(key)!r}')
    return diffs
