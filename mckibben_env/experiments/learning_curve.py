"""The learning curve: the deterministic policy evaluated while it trains.

Every ``eval_timesteps`` env steps the policy runs the fixed ``"steps"`` benchmark on the
nominal rig (``NOMINAL_EPISODES`` sensor-noise seeds) and on ``VALIDATION_RIGS`` validation
rigs. Validation rigs are ``Randomization().sample(VALIDATION_SEED_OFFSET + i)``: neither
training rigs (training lanes start from small seeds and continue their own streams) nor the
held-out test rigs (``rigsets.EVALUATION_SEED_OFFSET + i``), which are used only by the final
evaluation. The nominal episodes use the validation seeds for their noise too. Around a fitted
rig (a ``rigsets.RigNeighbourhood``) the nominal rig is the fit and the validation rigs are
drawn around it with the same seeds.

Each evaluation is a row of ``eval.csv`` in the run folder and ``eval/...`` scalars in
TensorBoard: ``timesteps``, ``wall_seconds`` (since training started, these evaluations included),
``nominal_iae`` [rad s], ``nominal_air_used`` [standard litres] (means over the noise seeds),
``validation_iae``, ``validation_air_used``, ``validation_return`` (medians over the
validation rigs; the return is the sum of the training reward over the episode).
``plot_curves`` draws them against the reference controllers.

Checkpoint selection (``TrainSettings.select_checkpoint``) keeps the policy of the point with
the highest ``validation_return``: the training objective itself, measured on rigs that are
neither trained on nor held out, so it weighs tracking against air exactly as the reward
does (as stable-baselines3's ``EvalCallback`` keeps its best model by mean reward).
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

import numpy as np

from mckibben_env.experiments.compare import metric_column
from mckibben_env.experiments.evaluate import run_policy
from mckibben_env.experiments.rigsets import RigNeighbourhood, held_out_seeds

EVAL_FILE = "eval.csv"
VALIDATION_SEED_OFFSET = 20_000_000
VALIDATION_RIGS = 8
NOMINAL_EPISODES = 2
# A point's keys, in eval.csv's order; its headers are csv_column(key), with the units.
COLUMNS = (
    "timesteps",
    "wall_seconds",
    "nominal_iae",
    "nominal_air_used",
    "validation_iae",
    "validation_air_used",
    "validation_return",
)


def validation_seeds(count: int = VALIDATION_RIGS) -> list[int]:
    """Reset seeds of the validation rigs (and of the nominal episodes' noise)."""
    return held_out_seeds(count, VALIDATION_SEED_OFFSET)


def score(
    policy,
    env_kwargs: dict,
    rigs: int = VALIDATION_RIGS,
    nominal_episodes: int = NOMINAL_EPISODES,
    neighbourhood: RigNeighbourhood | None = None,
) -> dict:
    """One learning-curve point for ``policy`` (SB3's ``predict``) on ``env_kwargs``
    (``BatchCore`` keyword arguments as ``compare.evaluation_env_kwargs`` gives them), on the
    nominal rig and the validation rigs of ``neighbourhood`` (default ``Rig()``, ``Randomization()``)."""
    neighbourhood = RigNeighbourhood() if neighbourhood is None else neighbourhood
    nominal = run_policy(
        policy, env_kwargs={**env_kwargs, "rig": neighbourhood.rig}, seeds=validation_seeds(nominal_episodes)
    )
    point = {
        "nominal_iae": float(np.mean([episode["iae"] for episode in nominal])),
        "nominal_air_used": float(np.mean([episode["air_used"] for episode in nominal])),
    }
    if rigs > 0:
        randomized = {**env_kwargs, **neighbourhood.randomized_kwargs()}
        validation = run_policy(policy, env_kwargs=randomized, seeds=validation_seeds(rigs))
        point["validation_iae"] = float(np.median([episode["iae"] for episode in validation]))
        point["validation_air_used"] = float(np.median([episode["air_used"] for episode in validation]))
        point["validation_return"] = float(np.median([episode["episode_return"] for episode in validation]))
    return point


def csv_column(key: str) -> str:
    """The ``eval.csv`` header of a point's ``key``: a metric's with its unit suffix
    (``compare.metric_column``: ``nominal_iae_rad_s``, ``validation_air_used_std_l``, ...)."""
    scope, _, metric = key.partition("_")
    return f"{scope}_{metric_column(metric)}" if scope in ("nominal", "validation") else key


def read_curve(run_dir) -> list[dict]:
    """The rows of a run folder's ``eval.csv`` as the callback's points (``COLUMNS``' keys;
    the headers without units of older files read too), as floats; empty if there is none."""
    path = Path(run_dir) / EVAL_FILE
    if not path.is_file():
        return []
    keys = {csv_column(key): key for key in COLUMNS}
    with path.open(newline="") as file:
        return [
            {keys.get(header, header): float(value) for header, value in row.items() if value != ""}
            for row in csv.DictReader(file)
        ]


def first_beating(curve: list[dict], reference_iae: float, key: str = "nominal_iae") -> dict | None:
    """The first row whose ``key`` is below ``reference_iae``, or None."""
    return next((row for row in curve if row.get(key, np.inf) < reference_iae), None)


def evaluation_callback(
    run_dir,
    env_settings: dict,
    eval_timesteps: int,
    rigs: int = VALIDATION_RIGS,
    latest: dict | None = None,
    neighbourhood: RigNeighbourhood | None = None,
    selected_folder=None,
    started: float | None = None,
):
    """An SB3 callback that adds a learning-curve point every ``eval_timesteps`` env steps
    (and one at the end of training; ``score`` on ``neighbourhood``), built on first use so
    that importing needs no torch; each point also replaces the contents of ``latest`` (for a
    progress display). With ``selected_folder``, the model and normalisation statistics of
    the point with the highest ``validation_return`` so far are saved there
    under a run folder's file names (``train.MODEL_FILE``, ``train.NORMALIZATION_FILE``) and the callback's ``selected`` holds
    that point. Wall times count from ``started`` (a ``time.perf_counter`` value; default the
    start of ``learn``)."""
    from stable_baselines3.common.callbacks import BaseCallback

    from mckibben_env.experiments.compare import evaluation_env_kwargs
    from mckibben_env.experiments.run_layout import MODEL_FILE, NORMALIZATION_FILE, TrainedPolicy

    path = Path(run_dir) / EVAL_FILE
    env_kwargs = evaluation_env_kwargs(env_settings)
    config = {"env": dict(env_settings)}

    class LearningCurve(BaseCallback):
        def _on_training_start(self) -> None:
            self.started = time.perf_counter() if started is None else started
            self.next_evaluation = 0
            self.selected: dict | None = None
            with path.open("w", newline="") as file:
                csv.writer(file).writerow([csv_column(column) for column in COLUMNS])

        def _evaluate(self) -> None:
            wall_seconds = time.perf_counter() - self.started
            # The live normalisation statistics; predict only reads them.
            policy = TrainedPolicy(self.model, self.model.get_vec_normalize_env(), config)
            point = {
                "timesteps": self.num_timesteps,
                "wall_seconds": wall_seconds,
                **score(policy, env_kwargs, rigs, neighbourhood=neighbourhood),
            }
            for key, value in point.items():
                if key not in ("timesteps", "wall_seconds"):
                    self.logger.record(f"eval/{key}", value)
            with path.open("a", newline="") as file:
                csv.writer(file).writerow([point.get(column, "") for column in COLUMNS])
            if latest is not None:
                latest.clear()
                latest.update(point)
            if selected_folder is not None and (
                self.selected is None or point["validation_return"] > self.selected["validation_return"]
            ):
                folder = Path(selected_folder)
                folder.mkdir(parents=True, exist_ok=True)
                self.model.save(folder / MODEL_FILE)
                self.model.get_vec_normalize_env().save(str(folder / NORMALIZATION_FILE))
                self.selected = point

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_evaluation:
                self._evaluate()
                self.next_evaluation = self.num_timesteps + eval_timesteps
            return True

        def _on_training_end(self) -> None:
            self._evaluate()

    return LearningCurve()


def plot_curves(path, curves: dict[str, list[dict]], references: dict[str, dict] | None = None) -> None:
    """IAE and air on the nominal benchmark (solid) and the validation rigs' medians (dashed)
    against wall time and env steps, one colour per curve (name -> ``read_curve`` rows, e.g.
    one per training seed), each reference controller (name -> its ``score``) as a dotted
    horizontal line at its nominal value."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, 2, figsize=(11, 7), sharey="row")
    references = references or {}
    for column, (x_key, x_label) in enumerate((("wall_seconds", "training wall time [s]"), ("timesteps", "env steps"))):
        for row_index, (metric, label) in enumerate((("iae", "IAE [rad s]"), ("air_used", "air [std L]"))):
            axis = axes[row_index, column]
            for index, (name, curve) in enumerate(curves.items()):
                x = [row[x_key] for row in curve]
                for scope, style in (("nominal", "-"), ("validation", "--")):
                    values = [row.get(f"{scope}_{metric}", np.nan) for row in curve]
                    axis.plot(x, values, style, color=f"C{index}", label=f"{name}, {scope}")
            for index, (name, reference) in enumerate(references.items()):
                value = reference.get(f"nominal_{metric}")
                if value is not None:
                    axis.axhline(value, color=f"C{len(curves) + index}", linestyle=":", label=f"{name}, nominal")
            axis.set_xlabel(x_label)
            axis.set_ylabel(label)
            axis.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    figure.suptitle("Learning curve: deterministic PPO on the 'steps' benchmark")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
