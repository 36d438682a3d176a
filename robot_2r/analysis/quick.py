"""The one figure robot-2r-sim prints after a run: RMS tracking error, from the bag."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from robot_2r.errors import Robot2RError


def rms_tracking_error(bag: Path) -> float | None:
    """RMS over the run of |p~(t_k) - p(q_k)| (m), p recomputed from /joint_states with the
    arm parameters the bag's own configuration holds."""
    from robot_2r.analysis.bag import load_run
    from robot_2r.analysis.metrics import tracking_error
    run = load_run(Path(bag))
    err = tracking_error(run)
    err = err[np.isfinite(err)]
    if err.size == 0:
        return None
    return float(np.sqrt(np.mean(err * err)))
