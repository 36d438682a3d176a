"""Pictures of a study (matplotlib, Agg), written to ``DIR/plots/``:

* ``history.png``: each objective against the trial number, with the best feasible value so
  far (Optuna's optimisation history; infeasible trials grey);
* ``pareto.png``: several objectives: Optuna's Pareto front (two or three objectives), the
  infeasible trials marked; one objective under constraints: the objective against the
  first constraint's metric, feasible and infeasible trials marked, the limit drawn, the
  best starred;
* ``importances.png``: the searched numbers' importances for the first objective (PED-ANOVA,
  Optuna's evaluator that needs no scikit-learn), when the study has enough trials.

Dimensions are the search's numbers (``impedance_controller.stiffness[0]``, see
:mod:`robot_2r.sweep.space`). A picture that cannot be drawn from the trials so far is left
out; what was written is returned.
"""
from __future__ import annotations

import warnings
from pathlib import Path

from robot_2r.tune.spec import TuneSpec

__all__ = ['write_plots']


def _save(ax, path: Path, title: str) -> Path:
    import matplotlib.pyplot as plt
    fig = ax.figure if hasattr(ax, 'figure') else ax.flat[0].figure
    fig.set_size_inches(8, 5.5)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _history(study, spec: TuneSpec, path: Path) -> Path:
    import matplotlib.pyplot as plt
    from optuna.visualization.matplotlib import plot_optimization_history
    n = len(spec.objectives)
    if n == 1:
        ax = plot_optimization_history(study, target_name=spec.objectives[0].key)
        return _save(ax, path, f'{spec.study}: {spec.objectives[0].direction} {spec.objectives[0].key}')
    fig, axes = plt.subplots(n, 1, squeeze=False)
    plt.close(fig)
    from robot_2r.tune.study import feasible
    for i, o in enumerate(spec.objectives):
        ax = axes[i][0]
        done = [t for t in study.get_trials(deepcopy=False) if t.state.name == 'COMPLETE']
        for ok, colour, label in ((True, 'tab:blue', 'feasible'), (False, '#bbbbbb', 'infeasible')):
            pts = [(t.number, t.values[i]) for t in done if feasible(t) == ok]
            if pts:
                ax.scatter(*zip(*pts), s=12, color=colour, label=label)
        ax.set_ylabel(o.key, fontsize=8)
        ax.legend(fontsize=7)
    axes[-1][0].set_xlabel('trial')
    return _save(axes[0][0], path, f'{spec.study}: the objectives trial by trial')


def _front_one(study, spec: TuneSpec, path: Path) -> Path | None:
    """One objective: its value against the first constraint's metric."""
    import matplotlib.pyplot as plt

    from robot_2r.tune.spec import metric_value
    from robot_2r.tune.study import best_trials, feasible
    if not spec.constraints:
        return None
    c = spec.constraints[0]
    fig, ax = plt.subplots()
    done = [t for t in study.get_trials(deepcopy=False) if t.state.name == 'COMPLETE']

    def x(t) -> float:
        v = metric_value(t.user_attrs['row'], c.key)
        return max(v) if isinstance(v, list) else v
    for ok, style in ((True, dict(color='tab:blue', marker='o', label='feasible')),
                      (False, dict(color='tab:red', marker='x', label='infeasible'))):
        pts = [(x(t), t.values[0]) for t in done if feasible(t) == ok]
        if pts:
            ax.scatter(*zip(*pts), s=18, **style)
    for bound in (c.low, c.high):
        if bound is not None:
            ax.axvline(bound, color='k', lw=0.8, ls='--', label=f'limit {bound:g}')
    best, _ = best_trials(study, spec)
    if best is not None:
        ax.scatter([x(best)], [best.values[0]], s=160, marker='*', color='gold', edgecolor='k', zorder=5,
                   label=f'best t{best.number:04d}')
    whole = isinstance(metric_value(done[0].user_attrs['row'], c.key), list)
    ax.set_xlabel(c.key + (' (max of the joints)' if whole else ''))
    ax.set_ylabel(spec.objectives[0].key)
    if spec.objectives[0].key.endswith('_m'):
        ax.set_yscale('log')
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(ax, path, f'{spec.study}: {spec.objectives[0].key} against {c.key} '
                 f'({len(spec.constraints)} constraint{"s" if len(spec.constraints) > 1 else ""})')


def _front(study, spec: TuneSpec, path: Path) -> Path | None:
    from optuna.visualization.matplotlib import plot_pareto_front
    if len(spec.objectives) == 1:
        return _front_one(study, spec, path)
    if len(spec.objectives) > 3:
        return None
    ax = plot_pareto_front(study, target_names=[o.key for o in spec.objectives])   # constraints: the trials'
    return _save(ax, path, f'{spec.study}: the Pareto front' + (' (infeasible trials marked)'
                                                                  if spec.constraints else ''))


def _importances(study, spec: TuneSpec, path: Path) -> Path | None:
    from optuna.importance import PedAnovaImportanceEvaluator
    from optuna.visualization.matplotlib import plot_param_importances
    if len([t for t in study.get_trials(deepcopy=False) if t.state.name == 'COMPLETE']) < 4:
        return None
    targets = {o.key: (lambda t, i=i: t.values[i]) for i, o in enumerate(spec.objectives)}
    key, target = next(iter(targets.items()))
    ax = plot_param_importances(study, evaluator=PedAnovaImportanceEvaluator(), target=target, target_name=key)
    return _save(ax, path, f'{spec.study}: the importance of each searched number for {key} (PED-ANOVA)')


def write_plots(folder: str | Path, study, spec: TuneSpec) -> list[Path]:
    """Every picture the trials so far allow, into ``folder``; the files written."""
    import matplotlib
    matplotlib.use('Agg')
    import optuna
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        for name, draw in (('history', _history), ('pareto', _front), ('importances', _importances)):
            target = folder / f'{name}.png'
            target.unlink(missing_ok=True)
            try:
                path = draw(study, spec, target)
            except (ValueError, RuntimeError, optuna.exceptions.OptunaError):
                path = None   # too few trials of the kind the picture needs
            if path is not None:
                written.append(path)
    return written
