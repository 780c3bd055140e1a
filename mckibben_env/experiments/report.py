"""What the ``mckibben`` commands write and print about a comparison: comparison.md, the CSVs,
summary.json, rigs.json and the plots (``write_comparison``), and the progress lines."""

from __future__ import annotations

import math
from pathlib import Path

from mckibben_env.experiments import run_folder


def print_training(summary) -> None:
    limit = " (stopped by the time limit)" if summary.stopped_by_time_limit else ""
    print(
        f"trained {summary.timesteps} steps in {summary.wall_seconds:.1f} s ({summary.steps_per_second:.0f} steps/s){limit}; run folder {summary.run_dir}"
    )


def write_comparison(
    out: Path,
    evaluations,
    rig_count: int,
    extra: dict | None = None,
    seed_policies: list[str] | None = None,
    neighbourhood=None,
) -> str:
    """Writes tables, plots and rigs of ``evaluations`` under ``out``; returns the markdown.
    Around a rig other than the default (``neighbourhood``) the markdown starts with a line
    naming it and summary.json holds it as ``rigs``.
    With ``seed_policies`` (the learner's evaluations, one per training seed), the learner's
    rows are the medians over those seeds (``compare.aggregate_seeds``) and the per-seed rows
    stay in the CSV and tables."""
    from mckibben_env.experiments import compare, rigsets

    rows = compare.summary_rows(evaluations)
    if seed_policies:
        rows += compare.aggregate_seeds(rows, seed_policies)
    ratios = compare.headline(rows)
    markdown = compare.markdown_table(rows)
    if seed_policies:
        markdown += "\n" + compare.seed_table(rows)
    if ratios:
        markdown += "\n" + compare.headline_text(ratios)
    retuned = compare.headline(rows, reference="pid_retuned")
    if "held_out_iae_ratio" in retuned:
        markdown += f"- held-out rigs vs the PID re-tuned per rig: PPO/PID IAE = {retuned['held_out_iae_ratio']:.2f}, air = {retuned['held_out_air_used_ratio']:.2f}\n"
        ratios = {**ratios, **{f"retuned_{key}": value for key, value in retuned.items() if key.startswith("held_out")}}
    fair = compare.fair_headline(rows)
    if fair:
        markdown += compare.fair_headline_text(fair)
        ratios = {**ratios, **fair}
    markdown += compare.level_end_goal_text(rows, seed_policies or ["ppo"])
    extra = dict(extra or {})
    if neighbourhood is not None and not neighbourhood.is_default:
        markdown = neighbourhood_line(neighbourhood) + markdown
        extra["rigs"] = neighbourhood.to_json()
    (out / "comparison.md").write_text(markdown)
    compare.write_rows_csv(out / "comparison.csv", rows)
    compare.write_rows_csv(out / "episodes.csv", compare.episode_rows(evaluations))
    (neighbourhood or rigsets.RigNeighbourhood()).save_rigs(out / "rigs.json", rig_count)
    run_folder.write_json(out / "summary.json", {"summary": rows, "headline": ratios, **extra})
    compare.plot_tracking(out / "tracking_steps.png", evaluations)
    if rig_count > 0:
        compare.plot_error_distribution(out / "error_distribution.png", evaluations)
        compare.plot_air_use(out / "air_use.png", evaluations)
    return markdown


def neighbourhood_line(neighbourhood) -> str:
    """A markdown line naming a non-default nominal rig and its neighbourhood."""
    return f"Rigs: {neighbourhood.describe()}.\n\n"


def learning_curve_text(summary: dict) -> str:
    reference = summary["reference"]
    lines = [f"\nLearning curve (nominal 'steps' benchmark, validation noise seeds): first below {reference}'s IAE"]
    for name, entry in summary["seeds"].items():
        when = entry["first_beats_reference_wall_seconds"]
        lines.append(
            f"- {name}: "
            + (
                "never"
                if when is None
                else f"after {when:.0f} s ({entry['first_beats_reference_timesteps']:.0f} env steps)"
            )
        )
    median = summary["median_first_beats_reference_wall_seconds"]
    lines.append(
        f"- median over seeds: {'never' if not math.isfinite(median) else f'{median:.0f} s'} (goal: within 180 s)"
    )
    return "\n".join(lines) + "\n"
