"""Mistakes on the command line end in one line on stderr naming the argument or file, exit
status 2, no traceback and nothing left behind (issue 14); run as a user would, in a real
subprocess. Inputs are checked before any work, so each case exits within a second or two."""

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
EXAMPLE = ROOT / "examples" / "data" / "synthetic_recording.csv"
HEADLINE_POLICY = ROOT / "docs" / "results" / "headline" / "ppo"


def _recording_spanning(seconds: float) -> str:
    return f"time,p1,p2\n0,250000,250000\n{seconds},250000,250000\n"


# Input files a case may name as {name}; each is written into the test's folder only when used.
FILES = {
    "big_field.csv": lambda: "time,p1,p2\n0,1,1\n" + "1" * 20_000_000 + ",1,1\n",
    "binary.csv": lambda: bytes(range(256)) * 64,
    "long.csv": lambda: _recording_spanning(1e7),
    "garbage.json": lambda: "{this is not json",
    "list.json": lambda: "[1, 2, 3]",
    "rig_out_of_range.json": lambda: json.dumps({"damping": -1.0}),
    "rig_unknown_field.json": lambda: json.dumps({"dampening": 1.0}),
    "gains_wrong_keys.json": lambda: json.dumps({"gains": {"kp": 1.0}}),
    "pid.json": lambda: (ROOT / "docs" / "results" / "headline" / "pid.json").read_text(),
    "valves_bad.csv": lambda: "inlet1,exhaust1,inlet2,exhaust2\n1,0,2,1\n",
    "empty_run/": None,
}

# case: (arguments, text the one error line must hold). {name} is a file of FILES, {example}
# the shipped recording, {headline} the committed policy, {out} the output path (which must
# not exist afterwards).
CASES = {
    # simulate
    "replay: a field of 20 MB": (["simulate", "--replay", "{big_field.csv}"], "big_field.csv: line 3"),
    "replay: a binary file": (["simulate", "--replay", "{binary.csv}"], "binary.csv: not a text CSV"),
    "replay: a file spanning 1e7 s": (["simulate", "--replay", "{long.csv}"], "at most 10000000"),
    "replay: a missing file": (["simulate", "--replay", "no/such.csv"], "no/such.csv: cannot read"),
    "replay: sample period 0": (["simulate", "--replay", "{example}", "--sample-period", "0"], "--sample-period"),
    "replay: sample period -1": (["simulate", "--replay", "{example}", "--sample-period", "-1"], "--sample-period"),
    "replay: sample period 1e-300": (["simulate", "--replay", "{example}", "--sample-period", "1e-300"], "samples"),
    "replay: sample period nan": (["simulate", "--replay", "{example}", "--sample-period", "nan"], "--sample-period"),
    "simulate: control period nan": (["simulate", "--control-dt", "nan"], "--control-dt"),
    "simulate: control period 0": (["simulate", "--control-dt", "0"], "--control-dt"),
    "simulate: control period 2 s": (["simulate", "--control-dt", "2"], "--control-dt"),
    "simulate: control period 1.5 ms": (["simulate", "--control-dt", "0.0015"], "--control-dt"),
    "simulate: 0 s": (["simulate", "--seconds", "0"], "--seconds"),
    "simulate: -1 s": (["simulate", "--seconds", "-1"], "--seconds"),
    "simulate: inf s": (["simulate", "--seconds", "inf"], "--seconds"),
    "simulate: 1e9 s": (["simulate", "--seconds", "1e9"], "--seconds"),
    "simulate: seed -1": (["simulate", "--seed", "-1"], "--seed"),
    "simulate: seed 2**64": (["simulate", "--seed", str(2**64)], "--seed"),
    "simulate: seed not a number": (["simulate", "--seed", "x"], "--seed"),
    "simulate: rig of garbage JSON": (["simulate", "--rig", "{garbage.json}"], "garbage.json"),
    "simulate: rig of a JSON list": (["simulate", "--rig", "{list.json}"], "list.json"),
    "simulate: rig out of range": (["simulate", "--rig", "{rig_out_of_range.json}"], "damping"),
    "simulate: rig with an unknown field": (["simulate", "--rig", "{rig_unknown_field.json}"], "dampening"),
    "simulate: missing rig file": (["simulate", "--rig", "no/rig.json"], "--rig no/rig.json"),
    "simulate: unknown valve model": (["simulate", "--valve-model", "piston"], "--valve-model"),
    "simulate: unknown pattern": (["simulate", "--pattern", "zigzag"], "--pattern"),
    "simulate: valve state 2": (["simulate", "--valves", "{valves_bad.csv}"], "valves_bad.csv: line 2"),
    "simulate: valves from a binary file": (["simulate", "--valves", "{binary.csv}"], "binary.csv"),
    # tune-pid
    "tune-pid: population 1": (["tune-pid", "--population", "1"], "--population"),
    "tune-pid: 0 iterations": (["tune-pid", "--iterations", "0"], "--iterations"),
    "tune-pid: seed -1": (["tune-pid", "--tune-seeds", "-1"], "--tune-seeds"),
    "tune-pid: unknown valve model": (["tune-pid", "--valve-model", "piston"], "--valve-model"),
    # evaluate
    "evaluate: gains file that is not JSON": (["evaluate", "--pid", str(README)], "not a PID gains file"),
    "evaluate: gains of garbage JSON": (["evaluate", "--pid", "{garbage.json}"], "garbage.json"),
    "evaluate: gains with unknown keys": (["evaluate", "--pid", "{gains_wrong_keys.json}"], "gains_wrong_keys.json"),
    "evaluate: missing gains file": (["evaluate", "--pid", "no/pid.json"], "--pid no/pid.json"),
    "evaluate: missing policy folder": (["evaluate", "--policy", "no/such/run"], "no/such/run"),
    "evaluate: folder that is no run": (["evaluate", "--policy", "{empty_run/}"], "not a training run folder"),
    "evaluate: no controller": (["evaluate"], "--policy"),
    "evaluate: -1 rigs": (["evaluate", "--bang-bang", "--rigs", "-1"], "--rigs"),
    "evaluate: 0 episodes": (["evaluate", "--bang-bang", "--episodes", "0"], "--episodes"),
    # compare: the policy is checked before the PID is tuned (no pid.json written)
    "compare: missing policy folder": (["compare", "--policy", "nope"], "--policy nope"),
    "compare: gains of garbage JSON": (["compare", "--policy", "nope", "--pid", "{garbage.json}"], "nope"),
    "compare: population 1": (["compare", "--policy", "nope", "--population", "1"], "--population"),
    "compare: a real policy, gains of garbage JSON": (
        ["compare", "--policy", "{headline}", "--pid", "{garbage.json}"],
        "--pid",
    ),
    "compare: a real policy, missing preview gains": (
        ["compare", "--policy", "{headline}", "--pid-preview", "no/preview.json"],
        "--pid-preview no/preview.json",
    ),
    "evaluate: a real policy, unknown valve model": (
        ["evaluate", "--policy", "{headline}", "--valve-model", "piston"],
        "--valve-model",
    ),
    # train
    "train: unknown target": (["train", "--target", "bogus", "--timesteps", "64"], "bogus"),
    "train: layer size that is not a number": (["train", "--net-arch", "64,x"], "--net-arch"),
    "train: learning-rate fraction past 1": (
        ["train", "--final-learning-rate-fraction", "1.5"],
        "--final-learning-rate-fraction",
    ),
    "train: negative final air weight factor": (
        ["train", "--final-air-weight-factor", "-1"],
        "final_air_weight_factor",
    ),
    "train: air weight end fraction 0": (["train", "--air-weight-end-fraction", "0"], "--air-weight-end-fraction"),
    "train: base rig probability 1.5": (["train", "--base-rig-probability", "1.5"], "--base-rig-probability"),
    "train: negative time limit": (["train", "--max-minutes", "-1"], "--max-minutes"),
    "train: seed -1": (["train", "--seed", "-1"], "--seed"),
    "train: 0 lanes": (["train", "--num-envs", "0"], "--num-envs"),
    "train: -1 recurrent units": (["train", "--recurrent-units", "-1"], "--recurrent-units"),
    "train: no critic LSTM without an LSTM": (["train", "--no-recurrent-critic"], "recurrent_critic = False"),
    "train: 0 timesteps": (["train", "--timesteps", "0"], "--timesteps"),
    "train: tracking weight nan": (["train", "--tracking-weight", "nan"], "--tracking-weight"),
    "train: negative switch weight": (["train", "--switch-weight", "-1"], "switch"),
    "train: negative pressure weight": (["train", "--pressure-weight", "-0.5"], "pressure"),
    "train: learning rate 0": (["train", "--learning-rate", "0"], "--learning-rate"),
    # An env flag's value is the core's to check, as --set's is: the message names the field.
    "train: unknown valve model": (["train", "--valve-model", "piston"], "valve_model: unknown variant `piston`"),
    "train: negative preview": (["train", "--preview-steps", "-1"], "preview_steps = -1 is invalid"),
    # PPO's settings in their ranges (train.PPO_RANGES), named with the range
    "train: discount 2": (["train", "--gamma", "2"], "--gamma: PPO setting gamma = 2 is invalid: must be in [0, 1]"),
    "train: discount -5": (["train", "--gamma", "-5"], "gamma = -5 is invalid: must be in [0, 1]"),
    "train: discount nan": (["train", "--gamma", "nan"], "--gamma"),
    "train: GAE lambda 1.5": (["train", "--gae-lambda", "1.5"], "gae_lambda = 1.5 is invalid: must be in [0, 1]"),
    "train: clip range 0": (["train", "--clip-range", "0"], "clip_range = 0 is invalid: must be in (0, 1]"),
    "train: negative entropy bonus": (["train", "--ent-coef", "-0.1"], "ent_coef"),
    "train: rollout of 2.5 steps": (["train", "--n-steps", "2.5"], "n_steps"),
    "train: 0 epochs": (["train", "--n-epochs", "0"], "n_epochs"),
    # files that are no files, and names that are no names
    "train: rig /dev/zero": (["train", "--rig", "/dev/zero"], "not a regular file"),
    "main: rig /dev/zero": (["main", "--rig", "/dev/zero"], "not a regular file"),
    "simulate: rig /dev/zero": (["simulate", "--rig", "/dev/zero"], "not a regular file"),
    "evaluate: gains /dev/zero": (["evaluate", "--pid", "/dev/zero"], "not a regular file"),
    "train: rig that is a folder": (["train", "--rig", "{empty_run/}"], "not a regular file"),
    # --set NAME=VALUE: any EnvConfig field, checked by the core before any work
    "train: --set an unknown field": (["train", "--set", "dampening=1"], "--set"),
    "train: --set without a value": (["train", "--set", "substep"], "NAME=VALUE"),
    "train: --set substep nan": (["train", "--set", "substep=NaN"], "substep"),
    "train: --set a target of the wrong kind": (["train", "--set", "preview_steps=true"], "preview_steps"),
    # main
    "main: negative time limit": (["main", "--max-minutes", "-1"], "--max-minutes"),
    "main: seed -1 among seeds": (["main", "--seeds", "0", "-1"], "--seeds"),
    "main: unknown target": (["main", "--target", "bogus"], "bogus"),
    "main: population 1": (["main", "--population", "1"], "--population"),
    "main: -1 rigs": (["main", "--rigs", "-1"], "--rigs"),
    # the rig loop and the generalisation benchmark
    "run: a missing controller file": (["run", "--port", "/dev/null", "--controller", "no/such.json"], "no/such.json"),
    "run: a controller that is not JSON": (
        ["run", "--port", "/dev/null", "--controller", "{garbage.json}"],
        "not a controller file",
    ),
    "run: a controller that is a list": (["run", "--port", "/dev/null", "--controller", "{list.json}"], "list.json"),
    "run: a folder as the controller": (["run", "--port", "/dev/null", "--controller", "{empty_run/}"], "empty_run"),
    **{
        f"run: {name}": (["run", "--port", "no/such/port", "--controller", "{pid.json}", flag, value], named)
        for name, flag, value, named in (
            ("0 s", "--seconds", "0", "--seconds"),
            ("nan s", "--seconds", "nan", "--seconds"),
            ("baud 0", "--baud", "0", "--baud"),
            ("an angle limit nan", "--max-angle", "nan", "max_angle_rad"),
            ("a negative angle limit", "--max-angle", "-1", "max_angle_rad"),
            ("a pressure floor above the limit", "--min-pressure", "1e9", "max_pressure_pa"),
            ("a negative reply timeout", "--reply-timeout-ms", "-5", "reply_timeout_s"),
            ("a deadline nan", "--deadline-ms", "nan", "deadline_s"),
            ("a wall period below the control period", "--wall-period-ms", "1", "wall_period_s"),
        )
    },
    "export: a missing policy": (["export", "--policy", "no/such"], "no/such"),
    "benchmark: 0 rigs": (["benchmark", "{empty_run/}", "--rigs", "0"], "rigs = 0"),
    "benchmark: a folder with no policies": (["benchmark", "{empty_run/}"], "ppo_seed"),
}


def _materialise(arguments: list[str], folder: Path) -> list[str]:
    result = []
    for argument in arguments:
        if argument.startswith("{") and argument.endswith("}"):
            name = argument[1:-1]
            if name == "example":
                argument = str(EXAMPLE)
            elif name == "headline":
                argument = str(HEADLINE_POLICY)
            elif name == "out":
                argument = str(folder / "out")
            else:
                path = folder / name
                make = FILES[name]
                if make is None:
                    path.mkdir()
                else:
                    content = make()
                    if isinstance(content, bytes):
                        path.write_bytes(content)
                    else:
                        path.write_text(content)
                argument = str(path)
        result.append(argument)
    return result


def _run(arguments: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mckibben_env.experiments.cli", *arguments],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
    )


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_mistake_is_one_line_exit_2_and_leaves_nothing_behind(case, tmp_path):
    arguments, named = CASES[case]
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    work = tmp_path / "work"
    work.mkdir()
    out = work / "results" / "out"
    started = time.perf_counter()
    result = _run([*_materialise(arguments, inputs), "--out", str(out)], cwd=work)
    elapsed = time.perf_counter() - started
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert "Traceback" not in result.stderr, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert named in lines[0], result.stderr
    # Nothing new: neither the output folder nor a parent made for it, nor anything else.
    assert sorted(work.rglob("*")) == [], f"{case} left {sorted(work.rglob('*'))}"
    # Checked before the work: no case trains, tunes or simulates first.
    assert elapsed < 30, f"{case} took {elapsed:.1f} s before failing"


def test_no_command_is_a_usage_error(tmp_path):
    result = _run([], cwd=tmp_path)
    assert result.returncode == 2 and "COMMAND" in result.stderr and result.stdout == "", result


@pytest.mark.parametrize(
    "command",
    [["main"], ["train"], ["tune-pid"], ["evaluate", "--bang-bang"], ["compare", "--policy", str(HEADLINE_POLICY)]]
    + [["simulate"], ["fit", "--recording", str(EXAMPLE)]],
    ids=lambda command: command[0],
)
def test_an_empty_out_is_refused_before_any_work(command, tmp_path):
    result = _run([*command, "--out", ""], cwd=tmp_path)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2 and len(lines) == 1, result.stderr
    assert "--out" in lines[0] and sorted(tmp_path.rglob("*")) == [], result.stderr


def test_an_unknown_subcommand_is_one_line(tmp_path):
    result = _run(["bogus"], cwd=tmp_path)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2 and len(lines) == 1 and "bogus" in lines[0], result.stderr


def test_tune_pid_refuses_a_folder_as_its_gains_file(tmp_path):
    folder = tmp_path / "existing"
    folder.mkdir()
    result = _run(["tune-pid", "--out", str(folder)], cwd=tmp_path)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2 and len(lines) == 1 and "--out" in lines[0], result.stderr
    assert sorted(tmp_path.rglob("*")) == [folder], "the existing folder stays, and nothing else appears"


def test_a_failed_command_keeps_an_existing_output_folder(tmp_path):
    out = tmp_path / "kept"
    out.mkdir()
    (out / "earlier.txt").write_text("an earlier result")
    result = _run(["simulate", "--seconds", "1e9", "--out", str(out)], cwd=tmp_path)
    assert result.returncode == 2
    assert (out / "earlier.txt").read_text() == "an earlier result"


def test_debug_shows_the_traceback(tmp_path):
    result = _run(["--debug", "evaluate", "--pid", str(README)], cwd=tmp_path)
    assert result.returncode != 0 and "Traceback" in result.stderr


@pytest.mark.parametrize(
    ("arguments", "named"),
    [
        (["--control-dt", "nan"], "control_dt"),
        (["--control-dt", "0"], "control_dt"),
        (["--seconds", "-1"], "--seconds"),
        (["--seconds", "nan"], "--seconds"),
        (["--latency-ms", "nan"], "latency_s"),
        (["--drop", "2"], "drop_probability"),
        (["--rig", "no/such.json"], "no/such.json"),
    ],
    ids=lambda value: " ".join(value) if isinstance(value, list) else None,
)
def test_a_simulated_rig_with_a_bad_setting_is_refused_before_its_port_opens(arguments, named, tmp_path):
    result = _run(["sim-rig", *arguments], cwd=tmp_path)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2 and len(lines) == 1 and named in lines[0], result.stderr
    assert result.stdout == "", "no port was printed"
