"""robot_2r: a planar 2R collaborative arm simulated as a ROS 2 node suite.

The public API:

* :func:`simulate` runs the suite once (what ``robot-2r-sim`` does) and returns a
  :class:`RunResult`.
* :func:`load` resolves and validates a configuration (scenario, parameter files,
  overrides) against the schema of :mod:`robot_2r.config`.
* :func:`sweep` runs every point of a sweep spec on Dask (what ``robot-2r-sweep`` does)
  and returns a :class:`SweepResult` (its table a pandas DataFrame).
* :func:`tune` runs an Optuna study of a spec's search on the same Dask workers (what
  ``robot-2r-tune`` does) and returns a :class:`TuneResult` (the study, the best trial or
  the Pareto front, the trials as a DataFrame).
* :class:`Robot2RError` is the one error type: a bad configuration, argument or input.
* :mod:`robot_2r.model` is the pure numpy model; :mod:`robot_2r.testing` has test
  helpers and the pytest fixtures; :mod:`robot_2r.topics` is the topic contract.
"""
from robot_2r import environment as _environment

_environment.prepare_command()  # a console command of the suite: its ROS libraries, before rclpy

from robot_2r.config import load  # noqa: E402
from robot_2r.errors import Robot2RError  # noqa: E402
from robot_2r.run import RunResult, simulate  # noqa: E402
from robot_2r.sweep import SweepResult, sweep  # noqa: E402
from robot_2r.tune import TuneResult, tune  # noqa: E402

__all__ = ['Robot2RError', 'RunResult', 'SweepResult', 'TuneResult', 'load', 'simulate', 'sweep', 'tune']
__version__ = '0.1.0'
