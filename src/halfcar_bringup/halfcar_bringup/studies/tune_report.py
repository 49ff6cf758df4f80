"""What a finished tune study writes: the best parameters, figures, tuned against default.

* ``best.yaml``: the best feasible trial's values as a ROS 2 parameter file (the form
  ``halfcar run --params`` and the nodes take; a pair parameter gets the value on both
  wheels).  With several objectives "best" is the feasible Pareto trial with the lowest
  first objective; ``pareto.csv`` lists the whole feasible front.
* ``trials.csv``: every trial: number, state, values, objectives, constraints.
* ``figures/history.png``: each objective per trial, the running best of the feasible
  ones; ``figures/pareto.png`` (two objectives or more: the first two).
* ``tuned_vs_default.md``: every case of `check_part` (default: the whole set, ``grid``)
  run with the default and with the tuned values, the objective metrics and the limits:
  overfitting to the tuned part shows there.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

from halfcar_plant.parameters import DOUBLE_PAIR

from halfcar_bringup.run.ros_params import write_parameters_file
from halfcar_bringup.studies.tune import CONSTRAINTS, TuneStudy, case_specs, evaluate, tables

if TYPE_CHECKING:
    import optuna
    from optuna.trial import FrozenTrial


def _complete(t) -> bool:
    return t.state.name == 'COMPLETE'


def feasible(t: FrozenTrial) -> bool:
    """A complete trial within every limit."""
    return _complete(t) and all(
        c <= 0.0 for c in t.user_attrs.get('constraints', [math.inf]))


def pareto(trials: Sequence[FrozenTrial]) -> list[FrozenTrial]:
    """The feasible trials no other feasible trial dominates (all objectives minimised)."""
    ok = [t for t in trials if feasible(t)]

    def dominates(a, b):
        return all(x <= y for x, y in zip(a.values, b.values)) and a.values != b.values

    return [t for t in ok if not any(dominates(o, t) for o in ok)]


def best_trial(trials: Sequence[FrozenTrial]) -> FrozenTrial | None:
    """The feasible Pareto trial with the lowest first objective (None: no feasible one)."""
    front = pareto(trials)
    return min(front, key=lambda t: (t.values, t.number)) if front else None


def parameter_doc(study: TuneStudy, values: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """``{node: {param: value}}`` of the tuned `values`."""
    per_node: dict[str, dict[str, Any]] = {}
    for r in study.ranges:
        v = values[r.name]
        spec = next(x for x in tables(study.controller)[r.node] if x.name == r.param)
        per_node.setdefault(r.node, {})[r.param] = [v, v] if spec.kind == DOUBLE_PAIR else v
    return per_node


def write_trials(path: Path, study: TuneStudy, trials: Sequence[FrozenTrial]) -> None:
    """``trials.csv``: one row per trial."""
    names = [r.name for r in study.ranges]
    with path.open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['number', 'state', *names, *[o.name for o in study.objectives],
                    *[f'{c}_limit' for c, _ in CONSTRAINTS], 'note'])
        for t in trials:
            note = t.user_attrs.get('killed') or t.user_attrs.get('failure') or (
                f'retry of {t.user_attrs["retry_of"]}' if 'retry_of' in t.user_attrs else '')
            w.writerow([t.number, t.state.name, *[t.params.get(n, '') for n in names],
                        *(t.values or [''] * len(study.objectives)),
                        *t.user_attrs.get('constraints', [''] * len(CONSTRAINTS)), note])


def draw(out: Path, study: TuneStudy, trials: Sequence[FrozenTrial]) -> list[Path]:
    """history.png and (several objectives) pareto.png."""
    import matplotlib   # heavy: only a finished study draws
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    done = [t for t in trials if _complete(t)]
    paths = []
    fig, axes = plt.subplots(len(study.objectives), 1, figsize=(7, 2.8 * len(study.objectives)),
                             squeeze=False)
    for i, (ax, o) in enumerate(zip(axes[:, 0], study.objectives)):
        ok = [t for t in done if feasible(t)]
        bad = [t for t in done if not feasible(t)]
        ax.plot([t.number for t in ok], [t.values[i] for t in ok], 'o', ms=4, label='feasible')
        ax.plot([t.number for t in bad], [t.values[i] for t in bad], 'x', ms=4, color='grey',
                label='breaks a limit')
        best, xs, ys = math.inf, [], []
        for t in sorted(ok, key=lambda t: t.number):
            best = min(best, t.values[i])
            xs.append(t.number)
            ys.append(best)
        ax.step(xs, ys, where='post', color='C3', label='best feasible')
        ax.set_xlabel('trial')
        ax.set_ylabel(o.name, fontsize=8)
        ax.legend(fontsize=7)
    fig.suptitle(f'halfcar tune: {study.controller} on {study.part}')
    fig.tight_layout()
    paths.append(out / 'history.png')
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    if len(study.objectives) >= 2:
        fig, ax = plt.subplots(figsize=(5.5, 4.5))
        front = pareto(trials)
        for group, style, label in ((done, 'x', 'trials'), (front, 'o', 'feasible Pareto front')):
            ax.plot([t.values[0] for t in group], [t.values[1] for t in group], style, ms=5,
                    label=label)
        ax.set_xlabel(study.objectives[0].name, fontsize=8)
        ax.set_ylabel(study.objectives[1].name, fontsize=8)
        ax.legend(fontsize=7)
        fig.tight_layout()
        paths.append(out / 'pareto.png')
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


def comparison(study: TuneStudy, tuned: dict[str, Any], executor, check_part: str,
               passive_of) -> str:
    """``tuned_vs_default.md``: the default and the tuned values on every case of
    `check_part`, with the passive car's objective metrics beside them."""
    metrics = sorted({o.metric for o in study.objectives})
    default, _ = evaluate(case_specs(check_part, study.controller, list(study.base)), executor)
    names = [n for n, _ in case_specs(check_part, study.controller, list(study.base))]
    mine, _ = evaluate(case_specs(check_part, study.controller, study.sources(tuned)),
                       executor)
    passive = passive_of(check_part)
    lines = [f'# {study.controller}: tuned against default on {check_part}', '',
             f'Tuned on `{study.part}`; values: '
             + ', '.join(f'`{k}={v:.6g}`' for k, v in tuned.items()), '',
             '| case | ' + ' | '.join(f'{m} passive / default / tuned' for m in metrics)
             + ' | worst limit ratio default / tuned |',
             '|---|' + '---|' * (len(metrics) + 1)]
    ratios = {m: [] for m in metrics}
    for i, name in enumerate(names):
        cells = []
        for m in metrics:
            cells.append(f'{passive[i][m]:.4g} / {default[i][m]:.4g} / {mine[i][m]:.4g}')
            ratios[m].append((default[i][m] / passive[i][m], mine[i][m] / passive[i][m]))
        worst = [max(r[k] for _, keys in CONSTRAINTS for k in keys) for r in
                 (default[i], mine[i])]
        lines.append(f'| {name} | ' + ' | '.join(cells) + f' | {worst[0]:.3f} / {worst[1]:.3f} |')
    lines.append('')
    for m in metrics:
        d = sum(a for a, _ in ratios[m]) / len(names)
        t = sum(b for _, b in ratios[m]) / len(names)
        lines.append(f'Mean over the {len(names)} cases of {m} / passive: default {d:.4f}, '
                     f'tuned {t:.4f} ({100 * (t - d) / d:+.1f} %).')
    return '\n'.join(lines) + '\n'


def write_outputs(out: Path, study: TuneStudy, s: optuna.Study, executor, passive_of,
                  check_part: str = 'grid', figures: bool = True) -> FrozenTrial | None:
    """Every output file of the module docstring; the best trial (None: none feasible)."""
    trials = s.get_trials(deepcopy=False)
    write_trials(out / 'trials.csv', study, trials)
    if len(study.objectives) > 1:
        with (out / 'pareto.csv').open('w', newline='') as f:
            w = csv.writer(f)
            w.writerow(['number', *[r.name for r in study.ranges],
                        *[o.name for o in study.objectives]])
            for t in pareto(trials):
                w.writerow([t.number, *[t.params[r.name] for r in study.ranges], *t.values])
    if figures:
        draw(out / 'figures', study, trials)
    best = best_trial(trials)
    if best is not None:
        write_parameters_file(out / 'best.yaml', parameter_doc(study, best.params))
        (out / 'tuned_vs_default.md').write_text(
            comparison(study, dict(best.params), executor, check_part, passive_of))
    return best
