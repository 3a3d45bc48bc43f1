"""The experiment's stage cache, on real subprocesses."""

import json
import logging
import threading
import time

import pytest

from lerobot_resample.experiment.stages import Stage, StageFailed, StageRunner


def write(path, text):
    return ["python", "-c", f"import pathlib; pathlib.Path({str(path)!r}).write_text({text!r})"]


def test_a_stage_runs_once_then_skips_and_reruns_when_it_or_its_input_changes(tmp_path):
    runner = StageRunner(tmp_path / "exp")
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    first = runner.run(Stage("t/a", write(a, "1"), [a]))
    assert a.read_text() == "1" and first["seconds"] > 0 and first["max_rss_mb"] > 1
    assert first["cpu_s"] >= 0  # a plain process: its own and its children's user + system time
    runner.run(Stage("t/b", write(b, "x"), [b], inputs=["t/a"]))
    b.write_text("touched")
    # Same command and same input: skipped, the output is left alone.
    assert runner.run(Stage("t/b", write(b, "x"), [b], inputs=["t/a"]))["key"] == runner.marker("t/b")["key"]
    assert b.read_text() == "touched"
    # The upstream stage changes: downstream reruns.
    runner.run(Stage("t/a", write(a, "2"), [a]))
    runner.run(Stage("t/b", write(b, "x"), [b], inputs=["t/a"]))
    assert b.read_text() == "x"
    # A missing output reruns the stage too.
    a.unlink()
    runner.run(Stage("t/a", write(a, "2"), [a]))
    assert a.read_text() == "2"
    log = (tmp_path / "exp" / "logs" / "t__a.log").read_text()
    assert log.splitlines()[0].endswith("write_text('2')")


def test_a_failed_stage_leaves_no_marker_and_says_where_the_log_is(tmp_path):
    runner = StageRunner(tmp_path / "exp")
    out = tmp_path / "out"
    with pytest.raises(StageFailed, match=r"(?s)exit 3.*boom"):
        runner.run(Stage("t/fail", ["python", "-c", "import sys; print('boom'); sys.exit(3)"], [out]))
    assert runner.marker("t/fail") is None
    with pytest.raises(StageFailed, match="has not finished"):
        runner.run(Stage("t/next", write(out, "x"), [out], inputs=["t/fail"]))


def test_a_resumable_stage_keeps_its_partial_output_only_for_the_same_command(tmp_path):
    runner = StageRunner(tmp_path / "exp")
    out = tmp_path / "partial"
    out.mkdir()
    (out / "done_part").write_text("kept")
    crash = Stage("t/r", ["python", "-c", "import sys; sys.exit(1)"], [out], resumable=True)
    (tmp_path / "exp" / "stages" / "t__r.started").write_text(runner.key(crash))
    with pytest.raises(StageFailed):
        runner.run(crash)  # a rerun of the interrupted command: the partial output stays
    assert (out / "done_part").is_file()
    other = Stage("t/r", ["python", "-c", "pass"], [out], resumable=True)
    runner.run(other)  # another command: its stale output is removed first
    assert not out.exists()
    assert json.loads((tmp_path / "exp" / "stages" / "t__r.json").read_text())["argv"] == other.argv


@pytest.mark.parametrize("saved", [["000010", "000020"], ["000010"]])
def test_a_training_killed_as_lerobot_moved_its_last_link_resumes_from_the_newest_checkpoint(tmp_path, saved):
    """LeRobot unlinks `checkpoints/last` and links it again after each save; a kill in between
    leaves whole checkpoints and no link. With two or more the newest is whole: the link is put
    back and the stage resumes. With one (maybe a first save cut off): it trains afresh."""
    runner = StageRunner(tmp_path / "exp")
    out = tmp_path / "train"
    for step in saved:
        (out / "checkpoints" / step / "pretrained_model").mkdir(parents=True)
        (out / "checkpoints" / step / "pretrained_model" / "train_config.json").write_text(step)
    resume_from = out / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    stage = Stage(
        "t/train",
        ["python", "-c", "pass"],
        [out],
        resumable=True,
        resume_argv=["python", "-c", "pass"],
        resume_from=resume_from,
        checkpoints=out / "checkpoints",
    )
    (tmp_path / "exp" / "stages" / "t__train.started").write_text(runner.key(stage))
    marker = runner.run(stage)
    if len(saved) == 2:
        assert marker.get("resumed") is True and resume_from.read_text() == "000020"
        assert (out / "checkpoints" / "last").readlink().name == "000020"
    else:  # negative control: nothing to trust, the partial output goes and the training restarts
        assert "resumed" not in marker and not out.exists()


def test_two_runners_reaching_one_stage_run_it_once(tmp_path, caplog):
    """Experiments on different seeds share the demos stage: the second waits, then skips it. The
    stage runs until the test lets it finish, and that happens only once the second runner has said
    it is waiting, so the wait itself is tested."""
    log, go = tmp_path / "runs.txt", tmp_path / "go"
    append_when_let = [
        "python",
        "-c",
        f"import pathlib, time\nwhile not pathlib.Path({str(go)!r}).exists(): time.sleep(0.05)\n"
        f"f = pathlib.Path({str(log)!r}); f.write_text(f.read_text() + 'ran\\n' if f.exists() else 'ran\\n')",
    ]
    stage = Stage("t/shared", append_when_let, [log])
    markers = []
    runs = [
        threading.Thread(target=lambda: markers.append(StageRunner(tmp_path / "exp").run(stage)))
        for _ in range(2)
    ]
    caplog.set_level(logging.INFO)
    runs[0].start()
    started = tmp_path / "exp" / "stages" / "t__shared.started"
    _wait_for(started.is_file)
    runs[1].start()
    _wait_for(lambda: "another run of this experiment is running it, waiting" in caplog.text)
    go.touch()
    for run in runs:
        run.join()
    assert log.read_text() == "ran\n"
    assert markers[0] == markers[1] and markers[0]["key"] == StageRunner(tmp_path / "exp").key(stage)


def _wait_for(condition, seconds: float = 60) -> None:
    deadline = time.monotonic() + seconds
    while not condition():
        assert time.monotonic() < deadline, "the condition never held"
        time.sleep(0.02)


def test_a_stage_key_follows_what_the_command_makes_and_the_version_not_its_spelling(tmp_path, monkeypatch):
    from lerobot_resample.experiment import stages

    runner = StageRunner(tmp_path / "exp")

    def key(*flags):
        return runner.key(Stage("t/a", ["lerobot-resample", "eval", *flags], []))

    reference = key("--seed=1", "--eval.n_episodes=5")
    assert key("--eval.n_episodes=5", "--seed=1") == reference  # flag order
    assert key("--seed=7", "--eval.n_episodes=5", "--seed=1") == reference  # the last value counts
    assert key("--seed=2", "--eval.n_episodes=5") != reference  # negative controls: a value,
    assert (
        runner.key(Stage("t/a", ["lerobot-resample", "mix", "--seed=1", "--eval.n_episodes=5"], []))
        != reference
    )
    monkeypatch.setattr(stages, "__version__", "0.2.0")  # the command, and the code that runs it
    assert key("--seed=1", "--eval.n_episodes=5") != reference


def test_lerobot_commands_run_forked_from_one_launcher_each_with_its_own_exit_code_and_log(tmp_path):
    """The package's and LeRobot's console scripts start from one launcher that has imported them:
    an exit 0, a refusal's exit 2 with its one line, a crash's exit 1 with its traceback, each with
    its own log; a command of another program is a plain process (negative control)."""
    runner = StageRunner(tmp_path / "exp")
    try:
        done = runner.run(Stage("t/help", ["lerobot-resample", "mix", "--help"], []))
        assert (
            done["max_rss_mb"] > 100
            and done["cpu_s"] > 0
            and "--ratio" in (tmp_path / "exp" / "logs" / "t__help.log").read_text()
        )
        with pytest.raises(StageFailed, match=r"(?s)exit 2.*--ratio is a fraction of frames in \[0, 1\)"):
            runner.run(Stage("t/refused", ["lerobot-resample", "mix", "--ratio=7"], []))
        crash = ["lerobot-train", "--policy.path=/nonexistent", "--dataset.repo_id=local/none"]
        with pytest.raises(StageFailed, match=r"(?s)exit 1.*line \d+, in .*HFValidationError"):
            runner.run(Stage("t/crash", crash, []))
        assert len(runner.launchers.started) == 1
        runner.run(Stage("t/plain", ["python", "-c", "pass"], []))
        assert len(runner.launchers.started) == 1
    finally:
        runner.close()
    assert [proc.returncode for proc in runner.launchers.started] == [0]
