"""Tuning: an Optuna study asks for trials, the sweep's point runner runs them on Dask
(docs/design.md section 12).

:func:`tune` (``robot-2r-tune``) validates a study spec (:mod:`robot_2r.tune.spec`, pure;
its search words those of :mod:`robot_2r.sweep.space`), asks and tells trials with as many
in flight as the cluster has workers, keeps the study in Optuna's RDB storage
(:mod:`robot_2r.tune.study`), and writes the best trial's parameter file and the pictures
(:mod:`robot_2r.tune.plots`).
"""
from robot_2r.tune.spec import TuneSpec, load_spec, parse_spec
from robot_2r.tune.study import TuneResult, tune

__all__ = ['TuneResult', 'TuneSpec', 'load_spec', 'parse_spec', 'tune']
