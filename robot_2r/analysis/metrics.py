"""Metrics of one recorded run: pure functions of a :class:`~robot_2r.analysis.bag.Run`.

Everything is recomputed from the recorded joint states with the model's kinematics
(eqs. 3.1-3.3, vectorised here and checked against :mod:`robot_2r.model` in the tests),
using the arm parameters stored in the bag.

Definitions (all times in s of simulated time, distances in m):

* Tracking error ``e(t_k) = |p~(t_k) - p(t_k)|`` with ``p = fk(q_k)``.
* **Transient**: the first ``settle`` seconds of the run (default :data:`SETTLE` = 1.0 s).
  A fixed window, so that a free run and a contact run of the same scenario are judged
  over the same samples. With Table 3.1 the arm starts 0.71 m from the target and has
  joined its periodic motion after about 1 s (see "time to converge"), so the default
  window holds the whole transient. "after transient" metrics use ``t >= t_0 + settle``.
* **Time to converge** (``time_to_converge_s``): the first time after which the motion
  stays within ``converge_tol`` (default 1 mm) of its own steady state, i.e. of where it is
  one target period ``T = 2 pi / f`` later: ``|p(t) - p(t + T)| <= tol`` for every t from
  then on (``p(t + T)`` linearly interpolated; checked while ``t + T`` is in the run). This
  is convergence to the periodic orbit, and it works for a contact run too (its steady
  state includes the contact). If the target does not move (f = 0 or ax = ay = 0) the
  steady state is the final position: ``|p(t) - p(t_end)| <= tol``. None when the run is
  shorter than one period or never settles.
* **Within threshold** (``time_within_threshold_s``): the first time after which
  ``e(t) <= threshold`` (default 5 mm) holds to the end of the run; None if the last
  sample is outside. With Table 3.1 the impedance controller lags the moving target by up
  to about 10 mm in steady state (no inertia compensation), so a free run reports None
  at 5 mm: that is a property of the controller, not of the analysis.
* Contact: ``|F_c|`` the magnitude of the contact force on C. Peak over the run, and
  peak after the transient (``peak_force_after_settle_N``, ``t >= t_0 + settle``, with
  its time); mean over the samples in contact (flag of ``/contact/state``); time in
  contact = samples in contact x dt (the wrench at t_k is held over [t_k, t_k + dt));
  episodes = separate intervals of contact; max penetration from ``/contact/state``.
* Torques: each joint's peak ``|tau|`` over the run of the command and of its terms, and of
  the command after the transient (``peak_command_after_settle_Nm``). With Table 3.1 the
  arm starts 0.71 m from the target, so the first step's command (about 281 N m at joint
  1) is the whole run's peak of every run; after the transient the peak is the one the
  motion and the contact ask for. The same fixed window as the tracking error, rather than
  one from the first contact's impact: a contact run and its free twin are judged over the
  same samples, and an impact inside the window (a wall in the arm's starting path) is
  part of the start, not of the steady contact. Runs no longer than ``settle``: None.
* Power balance (eq. 3.10): ``P_tau = tau_i . qd`` (tau_i recorded by the controller) and
  ``P_F = F . v`` with ``v = J(q) qd`` recomputed; reported as the largest ``|P_tau - P_F|``
  (W) and that divided by the largest ``|P_F|`` (relative, peak-normalised: a
  per-sample ratio blows up where the power crosses zero). They agree to rounding
  because tau_i = J^T F.
* Consistency checks, each a largest absolute difference: the command against the sum of
  its three recorded terms, the recorded F against K (p~ - p) + D (v~ - v) recomputed with
  the bag's gains, and (contact runs) the plant's external effort at t_k+1 against
  J(q_k)^T F_c(t_k).
"""
from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

import numpy as np

from robot_2r.analysis.bag import Run
from robot_2r.errors import Robot2RError

SETTLE = 1.0           # s, transient window
THRESHOLD = 0.005      # m, tracking-error band of time_within_threshold_s
CONVERGE_TOL = 0.001   # m, distance to the steady state of time_to_converge_s


# -- vectorised kinematics (eqs. 3.1-3.3) ------------------------------------------------

def end_effector(q: np.ndarray, l1: float, l2: float) -> np.ndarray:
    """P = (Cx, Cy) (n, 2) for joint angles q (n, 2), eq. 3.1."""
    q1, q12 = q[:, 0], q[:, 0] + q[:, 1]
    return np.stack((l1 * np.cos(q1) + l2 * np.cos(q12),
                     l1 * np.sin(q1) + l2 * np.sin(q12)), axis=1)


def jacobians(q: np.ndarray, l1: float, l2: float) -> np.ndarray:
    """J(q) (n, 2, 2), eq. 3.3."""
    q1, q12 = q[:, 0], q[:, 0] + q[:, 1]
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q12), np.cos(q12)
    jac = np.empty((len(q), 2, 2))
    jac[:, 0, 0] = -l1 * s1 - l2 * s12
    jac[:, 0, 1] = -l2 * s12
    jac[:, 1, 0] = l1 * c1 + l2 * c12
    jac[:, 1, 1] = l2 * c12
    return jac


def end_effector_velocity(q: np.ndarray, qd: np.ndarray, l1: float, l2: float) -> np.ndarray:
    """V = J(q) qd (n, 2), eq. 3.2."""
    return np.einsum('nij,nj->ni', jacobians(q, l1, l2), qd)


def joint_torque_of_force(q: np.ndarray, force: np.ndarray, l1: float, l2: float) -> np.ndarray:
    """J(q)^T F (n, 2) for forces on C (n, 2)."""
    return np.einsum('nji,nj->ni', jacobians(q, l1, l2), force)


def positions(run: Run) -> np.ndarray:
    """End-effector path p (n, 2) recomputed from the recorded q with the bag's arm."""
    arm = run.arm
    return end_effector(run.q, arm.l1, arm.l2)


def tracking_error(run: Run, p: np.ndarray | None = None) -> np.ndarray:
    """|p~ - p| (n,) in m."""
    p = positions(run) if p is None else p
    d = run.p_target - p
    return np.hypot(d[:, 0], d[:, 1])


# -- definitions --------------------------------------------------------------------------

def _first_time_staying(t: np.ndarray, ok: np.ndarray) -> float | None:
    """First t_k such that ok holds at every sample from k on; None if the last fails."""
    if ok.size == 0 or not ok[-1]:
        return None
    bad = np.nonzero(~ok)[0]
    return float(t[0] if bad.size == 0 else t[bad[-1] + 1])


def time_within(t: np.ndarray, error: np.ndarray, threshold: float) -> float | None:
    """First time after which ``error <= threshold`` to the end (NaN samples are skipped)."""
    keep = ~np.isnan(error)
    return _first_time_staying(t[keep], error[keep] <= threshold)


def target_period(run: Run) -> float | None:
    """Period 2 pi / f (s) of the target ellipse, None if the target does not move."""
    e = run.ellipse
    if e.f == 0.0 or (e.ax == 0.0 and e.ay == 0.0):
        return None
    return 2.0 * math.pi / abs(e.f)


def time_to_converge(t: np.ndarray, p: np.ndarray, period: float | None,
                     tol: float = CONVERGE_TOL) -> float | None:
    """First time after which ``|p(t) - p(t + period)| <= tol`` stays true (period None:
    ``|p(t) - p(t_end)| <= tol``); see the module docstring."""
    keep = ~np.isnan(p).any(axis=1)
    t, p = t[keep], p[keep]
    if t.size < 2:
        return None
    if period is None:
        d = np.hypot(*(p - p[-1]).T)
        return _first_time_staying(t, d <= tol)
    n = int(np.searchsorted(t, t[-1] - period, side='right'))
    if n < 1:
        return None
    later = t[:n] + period
    ahead = np.stack((np.interp(later, t, p[:, 0]), np.interp(later, t, p[:, 1])), axis=1)
    d = np.hypot(*(p[:n] - ahead).T)
    return _first_time_staying(t[:n], d <= tol)


def contact_intervals(t: np.ndarray, in_contact: np.ndarray,
                      dt: float) -> list[tuple[float, float]]:
    """Intervals [start, end) in s of consecutive samples in contact."""
    flag = np.concatenate(([False], in_contact.astype(bool), [False]))
    edges = np.diff(flag.astype(np.int8))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    return [(float(t[a]), float(t[b - 1] + dt)) for a, b in zip(starts, ends)]


def _time(x: float | None) -> float | None:
    """A time in s rounded to the ns, the resolution of the stamps."""
    return None if x is None else round(float(x), 9)


def _max(x: np.ndarray) -> float | None:
    x = x[~np.isnan(x)] if x.size else x
    return float(x.max()) if x.size else None


def _rms(x: np.ndarray) -> float | None:
    x = x[~np.isnan(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def _peak_abs(x: np.ndarray | None) -> list[float | None] | None:
    if x is None:
        return None
    return [_max(np.abs(x[:, j])) for j in range(x.shape[1])]


def _nanmax_abs(x: np.ndarray) -> float | None:
    return _max(np.abs(np.asarray(x, dtype=float)).reshape(-1))


# -- the report -------------------------------------------------------------------------

def power_balance(run: Run) -> dict[str, float | None] | None:
    """Eq. 3.10: tau_i . qd against F . v, v = J(q) qd (see the module docstring)."""
    if run.tau_i is None or run.force is None:
        return None
    arm = run.arm
    v = end_effector_velocity(run.q, run.qd, arm.l1, arm.l2)
    p_tau = np.einsum('ni,ni->n', run.tau_i, run.qd)
    p_f = np.einsum('ni,ni->n', run.force, v)
    diff = _nanmax_abs(p_tau - p_f)
    peak = _nanmax_abs(p_f)
    return {'max_abs_difference_W': diff, 'peak_power_W': peak,
            'relative_difference': None if diff is None or not peak else diff / peak}


def consistency(run: Run, p: np.ndarray) -> dict[str, float | None]:
    """Largest disagreements between recorded quantities that the contract ties together."""
    arm = run.arm
    out: dict[str, float | None] = {}
    if run.terms is not None:
        total = run.tau_g + run.tau_f + run.tau_i
        out['command_vs_terms_Nm'] = _nanmax_abs(run.tau_command - total)
    if run.force is not None:
        g = run.gains
        v = end_effector_velocity(run.q, run.qd, arm.l1, arm.l2)
        f = (run.p_target - p) @ np.asarray(g.K).T + (run.v_target - v) @ np.asarray(g.D).T
        out['force_vs_control_law_N'] = _nanmax_abs(run.force - f)
    if run.external_effort is not None and run.contact_force is not None and run.n > 1:
        expect = joint_torque_of_force(run.q[:-1], run.contact_force[:-1], arm.l1, arm.l2)
        out['external_effort_vs_contact_Nm'] = _nanmax_abs(run.external_effort[1:] - expect)
    return out


def _peak_at(t: np.ndarray, mag: np.ndarray) -> tuple[float | None, float | None]:
    """(largest value, its time) of ``mag`` over ``t``, NaN samples skipped; (None, None)
    when there is no sample."""
    if not mag.size or np.isnan(mag).all():
        return None, None
    k = int(np.nanargmax(mag))
    return float(mag[k]), _time(float(t[k]))


def contact_metrics(run: Run, settle: float = SETTLE) -> dict[str, Any] | None:
    """Peak (over the run and after ``settle``) and mean contact force, penetration, time in
    contact (None for a free run)."""
    if not run.has_contact:
        return None
    n = run.n
    fc = run.contact_force if run.contact_force is not None else np.full((n, 2), np.nan)
    mag = np.hypot(fc[:, 0], fc[:, 1])
    flag = run.in_contact
    flag = np.zeros(n, dtype=bool) if flag is None else flag
    pen = run.contact_state[:, 0] if run.contact_state is not None else np.full(n, np.nan)
    spans = contact_intervals(run.t, flag, run.dt)
    peak_at = None
    if not np.isnan(mag).all():
        peak_at = float(run.t[int(np.nanargmax(mag))])
    inside = mag[flag & ~np.isnan(mag)]
    after = run.t >= run.t[0] + settle
    late_peak, late_at = _peak_at(run.t[after], mag[after])
    return {
        'peak_force_N': _max(mag),
        'peak_force_at_s': _time(peak_at),
        'peak_force_after_settle_N': late_peak,
        'peak_force_after_settle_at_s': late_at,
        'mean_force_in_contact_N': float(inside.mean()) if inside.size else None,
        'max_penetration_m': _max(pen),
        'time_in_contact_s': _time(flag.sum() * run.dt),
        'contact_fraction': float(flag.mean()) if n else None,
        'episodes': len(spans),
        'first_contact_s': _time(spans[0][0]) if spans else None,
        'intervals_s': [[_time(a), _time(b)] for a, b in spans],
    }


def compute(run: Run, *, settle: float = SETTLE, threshold: float = THRESHOLD,
            converge_tol: float = CONVERGE_TOL) -> dict[str, Any]:
    """Every metric of the run as a JSON-ready dict (units in the key names)."""
    p = positions(run)
    err = tracking_error(run, p)
    t = run.t
    after = t >= t[0] + settle
    period = target_period(run)
    tracking = {
        'rms_m': _rms(err),
        'max_m': _max(err),
        'settle_s': settle,
        'rms_after_settle_m': _rms(err[after]),
        'max_after_settle_m': _max(err[after]),
        'final_m': float(err[-1]) if err.size and not np.isnan(err[-1]) else None,
        'time_to_converge_s': _time(time_to_converge(t, p, period, converge_tol)),
        'period_s': period,
        'converge_tolerance_m': converge_tol,
        'time_within_threshold_s': _time(time_within(t, err, threshold)),
        'threshold_m': threshold,
    }
    torques = {
        'peak_command_Nm': _peak_abs(run.tau_command),
        'peak_command_after_settle_Nm': _peak_abs(run.tau_command[after]) if after.any() else None,
        'peak_applied_Nm': _peak_abs(run.effort_applied),
        'peak_gravity_Nm': _peak_abs(run.tau_g),
        'peak_friction_Nm': _peak_abs(run.tau_f),
        'peak_impedance_Nm': _peak_abs(run.tau_i),
        'peak_external_Nm': _peak_abs(run.external_effort),
    }
    return {
        'bag': str(run.path),
        'kind': 'contact' if run.has_contact else 'free',
        'steps': run.n,
        'duration_s': run.duration,
        'dt_s': run.dt,
        'config_source': run.config_source,
        'recomputed': list(run.recomputed),
        'object': _object_description(run),
        'tracking': tracking,
        'contact': contact_metrics(run, settle),
        'torques': torques,
        'power_balance': power_balance(run),
        'consistency': consistency(run, p),
        'parameter_changes': [{k: c.get(k) for k in ('node', 'name', 'old', 'new', 'step', 't')}
                              for c in run.parameter_changes],
        'topics': {name: {'type': info.msgtype, 'count': info.count, 'decoded': info.decoded,
                          'missing': info.missing, 'off_grid': info.off_grid,
                          'duplicates': info.duplicates, 'stamp_mismatch': info.stamp_mismatch}
                   for name, info in run.topics.items()},
    }


def _object_description(run: Run) -> dict[str, Any] | None:
    if not run.has_contact:
        return None
    if run.object_replaced:   # the configured object was not in the run: nothing of it is told
        return {'shape': None, 'replaced': True,
                'note': "contact_emulator was not the suite's: the object is unknown; the contact "
                        'figures are what /contact/wrench recorded'}
    kind = run.config.get('contact_emulator', {}).get('shape')
    try:
        shape = run.shape
    except Robot2RError as err:
        return {'shape': kind, 'error': str(err)}
    fields = {name: list(value) if isinstance(value, tuple) else value
              for name, value in asdict(shape).items()}
    return {'shape': kind, **fields}


def json_safe(value: Any) -> Any:
    """``value`` (a metrics entry: dicts, lists, tuples, floats) as metrics.json holds it:
    NaN and inf become None (JSON null), tuples lists.

    >>> json_safe({'a': float('nan'), 'b': (1.5, float('inf'))})
    {'a': None, 'b': [1.5, None]}
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value
