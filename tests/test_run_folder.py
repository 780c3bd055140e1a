"""Output folders (issue 38, item 1): one writer at a time, a failed run clearly marked
partial and refused by its readers, `--out` checked before any work, atomic NaN-free JSON."""

import json
import math
import os
import socket
import subprocess
import sys

import pytest

from mckibben_env import McKibbenError
from mckibben_env.experiments import run_folder
from mckibben_env.experiments.cli import main
from mckibben_env.experiments.run_folder import LOCK_FILE, PARTIAL_FILE, RunFolderError


def _simulate(out) -> list[str]:
    return ["simulate", "--pattern", "square", "--seconds", "0.5", "--out", str(out)]


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def _lock(folder, pid, command="train"):
    folder.mkdir(parents=True, exist_ok=True)
    holder = {"pid": pid, "host": socket.gethostname(), "command": command, "started": "2026-01-01T00:00:00+00:00"}
    (folder / LOCK_FILE).write_text(json.dumps(holder))


def test_a_finished_command_leaves_no_lock_and_no_partial_mark(tmp_path):
    out = tmp_path / "run"
    assert main(_simulate(out)) == 0
    assert not (out / LOCK_FILE).exists() and not (out / PARTIAL_FILE).exists()
    assert any(out.iterdir())


def test_a_second_writer_is_refused_naming_the_holder_and_changes_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        _lock(out, holder.pid, "train")
        before = sorted(path.name for path in out.iterdir())
        assert main(_simulate(out)) == 2
        message = capsys.readouterr().err
        assert len(message.strip().splitlines()) == 1, message
        assert "being written by another run" in message
        assert f"process {holder.pid}" in message and "mckibben train" in message
        assert sorted(path.name for path in out.iterdir()) == before
        # The library refuses as the command line does.
        with pytest.raises(RunFolderError, match="being written by another run"):
            with run_folder.claimed(out, "train"):
                pass
    finally:
        holder.kill()
        holder.wait()


def test_a_lock_left_by_a_run_that_is_gone_is_taken_over(tmp_path):
    out = tmp_path / "run"
    _lock(out, _dead_pid())
    assert main(_simulate(out)) == 0
    assert not (out / LOCK_FILE).exists()


def test_two_commands_at_once_never_mix_a_folder(tmp_path):
    out = tmp_path / "run"
    script = (
        "import sys, time\n"
        "from mckibben_env.experiments import run_folder\n"
        "with run_folder.claimed(sys.argv[1], 'train'):\n"
        "    print('held', flush=True)\n"
        "    time.sleep(30)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", script, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        result = subprocess.run(
            [sys.executable, "-m", "mckibben_env.experiments.cli", *_simulate(out)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert result.returncode == 2, result.stderr
        assert "being written by another run" in result.stderr
        assert sorted(path.name for path in out.iterdir()) == sorted([LOCK_FILE, PARTIAL_FILE])
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.parametrize("name", ["", "   "])
def test_an_empty_out_is_refused_before_any_work(name, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "--pattern", "square", "--out", name]) == 2
    assert "--out" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_an_unwritable_out_is_refused_before_the_fit_runs(tmp_path, capsys):
    from mckibben_env import _core
    from mckibben_env.experiments import fit, replay

    recording = tmp_path / "recording.csv"
    replay.write_recording(recording, fit.synthetic_recording(_core.Rig(), seconds=2.0))
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    # Under a regular file no folder can be made, whoever runs the test (root included).
    status = main(
        ["fit", "--recording", str(recording), "--out", str(blocker / "fit"), "--no-progress", "--iterations", "1"]
    )
    assert status == 2
    error = capsys.readouterr().err
    assert "cannot make the folder" in error and "--out" in error


def test_a_failed_run_is_marked_partial_and_its_readers_refuse_it(tmp_path):
    from mckibben_env.experiments.train import read_config

    out = tmp_path / "run"
    with pytest.raises(RuntimeError):
        with run_folder.claimed(out, "train"):
            (out / "config.json").write_text("{}")
            raise RuntimeError("the training failed")
    assert (out / PARTIAL_FILE).exists() and not (out / LOCK_FILE).exists()
    with pytest.raises(RunFolderError, match="partial") as raised:
        read_config(out)
    assert isinstance(raised.value, McKibbenError)
    assert main(["evaluate", "--policy", str(out), "--out", str(tmp_path / "evaluation")]) == 2


def test_a_command_refused_before_writing_leaves_an_earlier_run_unmarked(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text("{}")
    with pytest.raises(ValueError):
        with run_folder.claimed(out, "train"):
            raise ValueError("bad input, found before any file was written")
    assert not (out / PARTIAL_FILE).exists()


def test_claims_nest_within_one_process(tmp_path):
    out = tmp_path / "run"
    with run_folder.claimed(out, "main"):
        with run_folder.claimed(out, "train"):
            run_folder.check_finished(out)  # its own writer may read it
        assert (out / LOCK_FILE).exists()
    assert not (out / LOCK_FILE).exists() and not (out / PARTIAL_FILE).exists()


def test_a_single_output_file_is_locked_beside_it(tmp_path):
    out = tmp_path / "results" / "pid.json"
    with run_folder.claimed(out, "tune-pid", single_file=True):
        assert (tmp_path / "results" / "pid.json.lock").exists()
        run_folder.write_json(out, {"kp_a": 1.0})
    assert json.loads(out.read_text()) == {"kp_a": 1.0}
    assert sorted(path.name for path in out.parent.iterdir()) == ["pid.json"]


def test_json_is_written_atomically_and_without_nan(tmp_path):
    path = tmp_path / "summary.json"
    run_folder.write_json(path, {"a": math.nan, "b": [1.0, math.inf, -math.inf], "c": {"d": 2}})
    text = path.read_text()
    assert json.loads(text) == {"a": None, "b": [1.0, None, None], "c": {"d": 2}}
    assert "NaN" not in text and "Infinity" not in text
    # A failed write leaves the earlier file and no temporary sibling.
    with pytest.raises(TypeError):
        run_folder.write_json(path, {"x": object()})
    assert json.loads(path.read_text())["c"] == {"d": 2}
    assert os.listdir(tmp_path) == ["summary.json"]


def test_an_atomic_write_gets_a_plain_files_mode_and_leaves_no_temporary(tmp_path):
    # Threads writing at once: each file gets the mode open() would give (0666 less the umask)
    # and no temporary sibling is left behind.
    import threading

    umask = os.umask(0o027)
    try:
        threads = [
            threading.Thread(target=run_folder.write_text, args=(tmp_path / f"file{index}.txt", f"{index}\n"))
            for index in range(16)
        ]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    finally:
        os.umask(umask)
    names = sorted(path.name for path in tmp_path.iterdir())
    assert names == sorted(f"file{index}.txt" for index in range(16))
    for index in range(16):
        path = tmp_path / f"file{index}.txt"
        assert path.read_text() == f"{index}\n"
        assert path.stat().st_mode & 0o777 == 0o640
