"""The ``mckibben`` subcommands' work, one function per command (``command_<name>(arguments)``,
returning the exit status): each checks its inputs (``checks``) before any work or output
folder, then runs (``pipeline``) and writes (``report``). ``cli`` parses and dispatches."""

from __future__ import annotations

from pathlib import Path

from mckibben_env.experiments import run_folder
from mckibben_env.experiments.arguments import (
    rig_neighbourhood,
    training_settings,
)
from mckibben_env.experiments.checks import (
    MAX_CONTROL_STEPS,
    BadInput,
    check_open_loop,
    check_pid,
    check_policy,
    check_rig,
    open_loop_substep,
)
from mckibben_env.experiments.pipeline import build_contenders, evaluate_contenders, tune_and_save
from mckibben_env.experiments.report import neighbourhood_line, print_training, write_comparison


def command_train(arguments) -> int:
    from mckibben_env.experiments.train import train

    settings = training_settings(arguments)
    summary = train(settings, arguments.out, progress=not arguments.no_progress)
    print_training(summary)
    return 0


def command_tune_pid(arguments) -> int:
    neighbourhood = rig_neighbourhood(arguments)
    out = Path(arguments.out)
    if out.is_dir():
        raise BadInput(f"--out {out}: is a folder; a gains file path (e.g. results/pid.json) is expected")
    out.parent.mkdir(parents=True, exist_ok=True)
    tune_and_save(arguments, out, arguments.valve_model, neighbourhood=neighbourhood)
    return 0


def command_evaluate(arguments) -> int:
    from mckibben_env.experiments import compare

    check_policy(arguments.policy)
    check_pid(arguments.pid, "--pid")
    neighbourhood = rig_neighbourhood(arguments, arguments.policy)
    contenders = build_contenders(arguments.policy, arguments.pid, arguments.bang_bang, arguments.valve_model)
    evaluations = evaluate_contenders(contenders, arguments, neighbourhood)
    out = Path(arguments.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = compare.summary_rows(evaluations)
    compare.write_rows_csv(out / "evaluation.csv", rows)
    compare.write_rows_csv(out / "episodes.csv", compare.episode_rows(evaluations))
    document = {"summary": rows} if neighbourhood.is_default else {"summary": rows, "rigs": neighbourhood.to_json()}
    run_folder.write_json(out / "evaluation.json", document)
    neighbourhood.save_rigs(out / "rigs.json", arguments.rigs)
    if not neighbourhood.is_default:
        print(neighbourhood_line(neighbourhood), end="")
    print(compare.markdown_table(rows))
    print(f"written to {out}")
    return 0


def command_compare(arguments) -> int:
    from mckibben_env.experiments.compare import learner_preview_steps
    from mckibben_env.experiments.run_layout import load_policy

    # The policy and the gains files are checked (and the policy loaded) before any tuning.
    check_policy(arguments.policy)
    check_pid(arguments.pid, "--pid")
    check_pid(arguments.pid_preview, "--pid-preview")
    neighbourhood = rig_neighbourhood(arguments, arguments.policy)
    preview_steps = learner_preview_steps(load_policy(arguments.policy).env_settings)
    out = Path(arguments.out)
    out.mkdir(parents=True, exist_ok=True)
    pid_path = arguments.pid
    if pid_path is None:
        pid_path = out / "pid.json"
        tune_and_save(arguments, pid_path, arguments.valve_model or "ramp", neighbourhood=neighbourhood)
    preview_pid_path = arguments.pid_preview
    if preview_pid_path is None and preview_steps > 0:
        preview_pid_path = out / "pid_preview.json"
        tune_and_save(arguments, preview_pid_path, arguments.valve_model or "ramp", preview_steps, neighbourhood)
    contenders = build_contenders(arguments.policy, pid_path, True, arguments.valve_model, preview_pid_path)
    evaluations = evaluate_contenders(contenders, arguments, neighbourhood)
    print(write_comparison(out, evaluations, arguments.rigs, neighbourhood=neighbourhood))
    print(f"written to {out}")
    return 0


def command_simulate(arguments) -> int:
    from mckibben_env.experiments import replay

    # Every input is read and checked before the output folder is made.
    rig = check_rig(arguments.rig)
    check_open_loop(arguments, rig)
    out = Path(arguments.out)
    if arguments.replay is not None:
        recording = replay.read_recording(arguments.replay)
        replay.check_replay_size(recording, arguments.sample_period)
        result = replay.replay_recording(recording, rig=rig, sample_period=arguments.sample_period)
        out.mkdir(parents=True, exist_ok=True)
        replay.write_replay_csv(out / "replay.csv", result)
        replay.plot_replay(out / "replay.png", result)
        summary = result.summary()
        run_folder.write_json(out / "replay.json", summary)
        if "max_error_percent" in summary:
            print(
                f"replayed {summary['samples']} samples ({summary['duration_s']:.2f} s): error max {summary['max_error_percent']:.3f}%, RMS {summary['rms_error_percent']:.3f}% of muscle length (thesis: within 5%)"
            )
        else:
            print(
                f"replayed {summary['samples']} samples ({summary['duration_s']:.2f} s); the file has no measured angle or length to compare with"
            )
        print(f"written to {out}")
        return 0
    if arguments.valves is not None:
        valves, title = replay.read_valve_sequence(arguments.valves), str(arguments.valves)
    else:
        valves, title = (
            replay.valve_pattern(
                arguments.pattern, seconds=arguments.seconds, control_dt=arguments.control_dt, seed=arguments.seed
            ),
            f"pattern {arguments.pattern!r}",
        )
    if len(valves) > MAX_CONTROL_STEPS:
        raise BadInput(f"--valves {arguments.valves}: {len(valves)} rows; at most {MAX_CONTROL_STEPS} control steps")
    trace = replay.simulate_valves(
        valves,
        rig=rig,
        valve_model=arguments.valve_model,
        noise=arguments.noise,
        control_dt=arguments.control_dt,
        substep=open_loop_substep(arguments.control_dt),
        seed=arguments.seed,
    )
    out.mkdir(parents=True, exist_ok=True)
    replay.write_trace_csv(out / "simulation.csv", trace)
    replay.plot_trace(out / "simulation.png", trace, title=title)
    print(
        f"simulated {len(valves)} control steps ({trace['time'][-1]:.2f} s) of {title}: final angle {trace['theta'][-1]:.3f} rad, air {trace['air_used'][-1]:.3f} std L"
    )
    print(f"written to {out}")
    return 0
