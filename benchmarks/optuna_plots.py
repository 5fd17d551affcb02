"""What Optuna's own plots show on a CMFBO study at mixed fidelities, against the z-aware figures.

Runs a CMFBO study on a test function of ``optuna_cmfbo.test_functions``: ``curriculum``
(``Curriculum(dim=3)``, optimum f = 1 at c* = (0.62, 0.28, 0.71) at z = 1, easy tasks score
0.5-1 almost everywhere) or ``misleading`` (the optimum below z ~ 0.8 is at (0.25, 0.3), the one
at z = 1 at (0.75, 0.8)), then prints what ``plot_optimization_history``,
``plot_param_importances`` and ``plot_contour`` show, next to the answer at full difficulty
(``optuna_cmfbo.best_trial``), and writes the plots (Optuna's matplotlib versions) and the
z-aware figures of ``optuna_cmfbo.figures`` as PNG files.

Usage::

    python benchmarks/optuna_plots.py                     # curriculum, seed 0, budget 20
    python benchmarks/optuna_plots.py --function misleading --out /tmp/plots
"""

from __future__ import annotations

import argparse
import os
import warnings
from pathlib import Path

import numpy as np
import optuna

from optuna_cmfbo import CMFBOSampler, CostBudget, best_trial
from optuna_cmfbo.figures import best_at_full_difficulty_figure, fidelity_figure, write_pngs
from optuna_cmfbo.test_functions import Curriculum, MultiFidelityFunction, get_function


def run_study(name: str, seed: int, budget: float) -> tuple[optuna.Study, MultiFidelityFunction]:
    function = Curriculum(dim=3) if name == "curriculum" else get_function(name)
    study = optuna.create_study(direction="maximize", sampler=CMFBOSampler(seed=seed))
    study.optimize(function.make_objective(seed=seed), callbacks=[CostBudget(budget)])
    return study, function


def contour_peak(study: optuna.Study) -> tuple[float, float, float]:
    """Where Optuna's x_0-x_1 contour has its maximum: (x_0, x_1, interpolated value)."""
    figure = optuna.visualization.plot_contour(study, params=["x_0", "x_1"])
    contour = next(trace for trace in figure.data if trace.type == "contour")
    grid = np.array(contour.z, dtype=float)
    i, j = np.unravel_index(np.nanargmax(grid), grid.shape)
    return float(contour.x[j]), float(contour.y[i]), float(grid[i, j])


def save_optuna_plots(study: optuna.Study, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure
    from optuna.visualization import matplotlib as optuna_mpl

    paths = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        for name, plot in (
            ("optuna_history", lambda: optuna_mpl.plot_optimization_history(study)),
            ("optuna_importances", lambda: optuna_mpl.plot_param_importances(study)),
            ("optuna_contour", lambda: optuna_mpl.plot_contour(study, params=["x_0", "x_1"])),
        ):
            ax = plot()
            fig = ax.figure if hasattr(ax, "figure") else ax.flat[0].figure
            assert isinstance(fig, Figure)  # the plot's own figure, never a SubFigure
            fig.set_size_inches(6.4, 4.0)
            fig.tight_layout()
            path = out / f"{name}.png"
            fig.savefig(path, dpi=80)
            plt.close(fig)
            paths.append(path)
    return paths


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--function", choices=["curriculum", "misleading"], default="curriculum")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--budget", type=float, default=20.0, help="cost budget (lambda units)")
    parser.add_argument("--out", default="docs/img", help="folder for the PNG files")
    args = parser.parse_args()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    study, function = run_study(args.function, args.seed, args.budget)
    trials = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    n_full = sum(t.params["z"] == 1.0 for t in trials)
    print(
        f"{args.function}, seed {args.seed}: {len(trials)} COMPLETE trials, {n_full} at z = 1, "
        f"budget {args.budget:g}"
    )

    optuna_best = study.best_trial
    answer = best_trial(study)
    x_best = np.array([[optuna_best.params[n] for n in function.param_names]])
    print(
        f"study.best_trial: trial {optuna_best.number}, z = {optuna_best.params['z']:.3g}, "
        f"value {optuna_best.value:.4f}; its x at z = 1 scores "
        f"{function.value(x_best, 1.0)[0]:.4f}"
    )
    print(f"best_trial (z = 1): trial {answer.number}, value {answer.value:.4f}")
    history = optuna.visualization.plot_optimization_history(study)
    best_line = next(trace for trace in history.data if trace.name == "Best Value")
    print(
        f"plot_optimization_history: 'Best Value' ends at {best_line.y[-1]:.4f} "
        f"(trial {optuna_best.number}, z = {optuna_best.params['z']:.3g})"
    )
    importances = optuna.importance.get_param_importances(study, target=None)
    print(
        "plot_param_importances (fANOVA on all trials): "
        + ", ".join(f"{name} {value:.3f}" for name, value in importances.items())
    )
    x0, x1, peak = contour_peak(study)
    print(
        f"plot_contour(x_0, x_1): maximum {peak:.3f} at ({x0:.2f}, {x1:.2f}); the optimum at "
        f"z = 1 is at ({function.optimizers[0, 0]:.2f}, {function.optimizers[0, 1]:.2f})"
    )
    out = Path(args.out) / args.function
    out.mkdir(parents=True, exist_ok=True)
    paths = save_optuna_plots(study, out)
    ours = write_pngs(
        {
            "best": best_at_full_difficulty_figure(study, cost_unit="cost units"),
            "fidelity": fidelity_figure(study),
        },
        out,
        dpi=80,
    )
    for path in [*paths, *ours]:
        print(f"wrote {path} ({path.stat().st_size // 1024} KB)")


if __name__ == "__main__":
    main()
