"""Studies on real Dask clusters, each trial a real run of the suite, the study in a real
SQLite database: a seeded study is the same twice; an infeasible trial is never the best;
best.yaml runs the best trial again bit for bit; a study stopped by a signal keeps its
trials and resumes to its count; two workers run trials at once; a failed run is a failed
trial, not the study's end."""
from __future__ import annotations

import contextlib
import io
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest
import yaml
from tunecase import DURATION, SPEC, same, spec

import robot_2r
from robot_2r.sweep.table import flatten
from robot_2r.tune.study import counted


def params_of(study) -> list[dict]:
    return [t.params for t in sorted(study.trials, key=lambda t: t.number)]


@pytest.fixture(scope='module')
def random_study(one_worker, tmp_path_factory):
    """Six seeded random trials, no constraint: the reference the constrained study repeats."""
    out = tmp_path_factory.mktemp('tune') / 'random'
    return robot_2r.tune(spec(sampler='random', seed=3, trials=6), out=out, client=one_worker, plots=False)


def test_a_seeded_study_on_one_worker_gives_the_same_trials_twice(one_worker, tmp_path):
    a = robot_2r.tune(SPEC, out=tmp_path / 'a', client=one_worker, plots=False)
    b = robot_2r.tune(SPEC, out=tmp_path / 'b', client=one_worker, plots=False)
    assert len(a.trials) == len(b.trials) == SPEC['trials']
    assert params_of(a.study) == params_of(b.study)
    assert len({json.dumps(p, sort_keys=True) for p in params_of(a.study)}) == SPEC['trials']   # five points
    rows_a, rows_b = a.trials.to_dict('records'), b.trials.to_dict('records')
    assert [r['point'] for r in rows_a] == ['t0000', 't0001', 't0002', 't0003', 't0004']
    for ra, rb in zip(rows_a, rows_b):
        assert ra['status'] == 'ok' and not same(ra, rb), same(ra, rb)
    assert a.best.number == b.best.number and a.best.values == b.best.values
    assert a.best.values[0] == min(r['tracking.rms_m'] for r in rows_a)   # no constraint: all feasible


def test_an_infeasible_trial_is_never_the_best(random_study, one_worker, tmp_path):
    rows = random_study.trials.to_dict('records')
    fastest = min(rows, key=lambda r: r['tracking.rms_m'])
    # a force limit just under the best tracker's force, with some trial still under it
    under = [r['contact.peak_force_N'] for r in rows if r['contact.peak_force_N'] < fastest['contact.peak_force_N']]
    assert under, 'the best tracker presses least: no limit makes it infeasible'
    limit = (max(under) + fastest['contact.peak_force_N']) / 2
    constrained = robot_2r.tune(spec(sampler='random', seed=3, trials=6,
                                     constraints={'contact.peak_force_N': {'max': limit}}),
                                out=tmp_path / 'limited', client=one_worker)
    assert params_of(constrained.study) == params_of(random_study.study)   # the same six runs
    frame = constrained.trials
    feasible = frame[frame['contact.peak_force_N'] <= limit]
    assert list(frame['feasible']) == list(frame['contact.peak_force_N'] <= limit)
    best = constrained.best
    assert best is not None and f't{best.number:04d}' != fastest['point']
    assert best.values[0] == feasible['tracking.rms_m'].min() > fastest['tracking.rms_m']
    assert constrained.front == [best] and constrained.summary()['best']['trial'] == f't{best.number:04d}'
    stored = optuna.load_study(study_name='robot_2r', storage=f'sqlite:///{tmp_path / "limited" / "study.db"}')
    for t in stored.trials:   # the constraints are in the database: Optuna's and the trial's own
        key = f'contact.peak_force_N <= {limit!r}'
        assert t.user_attrs['constraints'] == {key: t.user_attrs['row']['contact.peak_force_N'] - limit}
        assert t.system_attrs[f'constraints:{key}'] == t.user_attrs['constraints'][key]
    plots = sorted(p.name for p in (tmp_path / 'limited' / 'plots').iterdir())
    assert plots == ['history.png', 'importances.png', 'pareto.png']
    assert (tmp_path / 'limited' / 'best.yaml').is_file()


def rerun(params: Path, tmp_path: Path) -> tuple[dict, dict]:
    """robot-2r-sim --params-file PARAMS plus robot-2r-analyze: (metrics entry, sim's JSON)."""
    from robot_2r import sim
    from robot_2r.analysis import cli
    bag, report = tmp_path / 'bag', tmp_path / 'report'
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        assert sim.main(['--scenario', SPEC['scenario'], '--params-file', str(params), '--bag', str(bag),
                         '--quiet', '--json']) == 0
        assert cli.main([str(bag), '--out', str(report)]) == 0
    entry = flatten(json.loads((report / 'metrics.json').read_text())['runs'][0])
    return entry, json.loads(stdout.getvalue().splitlines()[0])


def differences(row: dict, entry: dict) -> list[str]:
    return [f'{k}: study {row.get(k)!r} != single run {v!r}' for k, v in entry.items()
            if k != 'bag' and not k.startswith('figures.') and row.get(k, 'missing') != v]


def test_best_yaml_runs_the_best_trial_again_bit_for_bit(random_study, tmp_path):
    best = random_study.best
    row = random_study.trials.set_index('point').loc[f't{best.number:04d}'].to_dict()
    params = random_study.out / 'best.yaml'
    text = params.read_text()
    assert text.startswith(f'# trial t{best.number:04d} of study ')
    assert yaml.safe_load(text)['plant']['ros__parameters']['duration'] == DURATION
    entry, run = rerun(params, tmp_path)
    assert entry['tracking.rms_m'] == best.values[0] == row['tracking.rms_m']
    assert not differences(row, entry), '\n'.join(differences(row, entry))
    assert run['steps'] == row['steps'] == round(DURATION / 0.001)


def test_a_bound_is_run_exactly_and_the_row_and_file_carry_it(random_study, tmp_path):
    """A range is drawn widened by EDGE and clipped: a bound is run exactly (never on the old
    code, which drew inside the box); Optuna's params keep the number drawn beyond it, while
    the trial's values, its row and its parameter file hold the bound, and that file runs
    the trial again bit for bit."""
    from robot_2r.tune.spec import parse_spec
    from robot_2r.tune.study import clip, params_file
    tune_spec = parse_spec(spec(sampler='random', seed=3, trials=6))
    dims = {d.name: (term.key, i, d) for term in tune_spec.terms for i, d in enumerate(term.dimensions)}
    rows = random_study.trials.set_index('point')
    on_bound = []
    for t in sorted(random_study.study.trials, key=lambda t: t.number):
        row = rows.loc[f't{t.number:04d}'].to_dict()
        for name, drawn in t.params.items():
            key, _, d = dims[name]
            index = int(name[len(key) + 1:-1])
            ran = clip(d, drawn)
            assert t.user_attrs['values'][key][index] == row[key][index] == ran
            assert d.low <= ran <= d.high
            if drawn != ran:
                assert ran in (d.low, d.high) and not d.low <= drawn <= d.high
                on_bound.append((t, key, index, ran))
    assert on_bound, 'no bound was run: the range is not widened'
    t, key, index, bound = on_bound[0]
    path = tmp_path / 'clipped.yaml'
    path.write_text(params_file(tune_spec, t.user_attrs['values'], t))
    node, name = key.split('.')
    assert yaml.safe_load(path.read_text())[node]['ros__parameters'][name][index] == bound
    entry, _ = rerun(path, tmp_path)
    row = rows.loc[f't{t.number:04d}'].to_dict()
    assert not differences(row, entry), '\n'.join(differences(row, entry))


def test_drawn_range_widens_each_side_in_the_dimension_s_own_scale():
    import math

    from robot_2r.sweep.space import Dimension
    from robot_2r.tune.study import EDGE, clip, drawn_range
    low, high = drawn_range(Dimension('k', 100.0, 3000.0, log=True))
    assert math.log(100.0 / low) == pytest.approx(EDGE * math.log(30.0)) == pytest.approx(math.log(high / 3000.0))
    assert drawn_range(Dimension('d', 5.0, 200.0)) == pytest.approx((5.0 - EDGE * 195.0, 200.0 + EDGE * 195.0))
    assert drawn_range(Dimension('x', 2.0, 2.0)) == (2.0, 2.0)
    d = Dimension('d', 5.0, 200.0)
    assert (clip(d, -3.0), clip(d, 5.0), clip(d, 42.0), clip(d, 230.0)) == (5.0, 5.0, 42.0, 200.0)


def _finished(db: Path) -> int:
    try:
        study = optuna.load_study(study_name='robot_2r', storage=f'sqlite:///{db}')
    except Exception:  # noqa: BLE001 - not created yet
        return 0
    return sum(t.state.name == 'COMPLETE' for t in study.trials)


def test_a_signal_keeps_the_finished_trials_and_resume_ends_with_the_count(one_worker, tmp_path):
    path = tmp_path / 'spec.yaml'
    # 4 s trials: warm runs take a 0.3 s trial in about 0.1 s, and the signal, sent once the
    # first trial is in the database, must find trials left
    path.write_text(yaml.safe_dump(spec(trials=4, sampler='random', duration=4.0), sort_keys=False))
    out = tmp_path / 'out'
    proc = subprocess.Popen([sys.executable, '-m', 'robot_2r.tune.cli', str(path), '--out', str(out),
                             '--workers', '1', '--quiet'], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while _finished(out / 'study.db') < 1 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        asked = time.monotonic()
        _, stderr = proc.communicate(timeout=60)
        took = time.monotonic() - asked
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert stderr.splitlines()[-1].startswith('robot-2r-tune: stopped by a signal (SIGINT): ')
    assert 'Traceback' not in stderr and took < 15.0, (took, stderr)
    stopped = optuna.load_study(study_name='robot_2r', storage=f'sqlite:///{out / "study.db"}')
    first = [t.number for t in counted(stopped)]
    assert 1 <= len(first) < 4
    told = [t for t in stopped.trials if 'stopped' in t.user_attrs]
    assert all(t.state.name == 'FAIL' and t.user_attrs['stopped'] == 'SIGINT' for t in told)

    resumed = robot_2r.tune(path, out=out, client=one_worker, resume=True, plots=False)
    numbers = [t.number for t in counted(resumed.study)]
    assert len(numbers) == 4 and len(set(numbers)) == 4 and numbers[:len(first)] == first
    assert list(resumed.trials['point']) == [f't{n:04d}' for n in numbers]
    assert all(s == 'ok' for s in resumed.trials['status'])
    with pytest.raises(robot_2r.Robot2RError, match='holds study .robot_2r. already; --resume it'):
        robot_2r.tune(path, out=out, client=one_worker)
    with pytest.raises(robot_2r.Robot2RError, match='the spec differs'):
        robot_2r.tune(spec(trials=4, seed=2), out=out, client=one_worker, resume=True)


def test_two_workers_run_trials_at_once(tmp_path):
    result = robot_2r.tune(spec(trials=4, sampler='random'), out=tmp_path / 'two', workers=2, plots=False)
    trials = sorted(counted(result.study), key=lambda t: t.number)
    assert len(trials) == 4 and len(set(result.trials['worker'])) == 2
    spans = [(t.datetime_start, t.datetime_complete) for t in trials]
    overlapping = [(a, b) for i, a in enumerate(spans) for b in spans[i + 1:] if a[0] < b[1] and b[0] < a[1]]
    assert overlapping, spans


def test_a_failed_run_is_a_failed_trial_and_the_study_goes_on(one_worker, tmp_path):
    # 1 us to find every node ready: each trial's plant gives up before its first step
    failing = spec(trials=2, fixed={'contact_emulator.point': [0.5, 0.0], 'plant.start_timeout': 1e-6})
    result = robot_2r.tune(failing, out=tmp_path / 'failing', client=one_worker)
    assert result.best is None and result.front == [] and len(result.trials) == 2
    assert [t.state.name for t in result.study.trials] == ['FAIL', 'FAIL']
    assert all(t.user_attrs['row']['failure'] for t in result.study.trials)
    assert list(result.trials['status']) == ['failed', 'failed']
    assert not (tmp_path / 'failing' / 'best.yaml').exists()
