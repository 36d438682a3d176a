"""Sweeps: hundreds of runs of the suite on Dask, one row a run (docs/design.md section 11).

:func:`sweep` (``robot-2r-sweep``) expands a spec (:mod:`robot_2r.sweep.spec`, pure) into
points, runs each on a Dask worker (:mod:`robot_2r.sweep.engine`, :mod:`robot_2r.sweep.task`)
and writes each row as its run ends (:mod:`robot_2r.sweep.table`), then the pictures
(:mod:`robot_2r.sweep.plots`).
"""
from robot_2r.sweep.engine import SweepResult, sweep
from robot_2r.sweep.spec import Point, SweepSpec, load_spec, parse_spec

__all__ = ['Point', 'SweepResult', 'SweepSpec', 'load_spec', 'parse_spec', 'sweep']
