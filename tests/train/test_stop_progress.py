"""Issue 34: star train's progress (a bar, or lines with loss, steps/s and ETA) and its
Ctrl-C / SIGTERM, which write the resume state before the run stops."""

from __future__ import annotations

import logging
import signal
from dataclasses import replace
from pathlib import Path

import pytest

from star_retarget.data.progress import StepProgress, track
from star_retarget.model.config import ModelConfig
from star_retarget.train import loop, train
from star_retarget.train.stop import StopRequest

from .test_train import _config, _log


def test_a_signal_is_a_request_until_stop_delivers_it(python_sigint) -> None:
    with StopRequest() as stop:
        assert not stop.requested()
        signal.raise_signal(signal.SIGINT)  # no KeyboardInterrupt yet: the step goes on
        assert stop.requested() and stop.signum == signal.SIGINT
        with pytest.raises(KeyboardInterrupt):
            stop.stop()  # the previous handler (Python's) raises it now
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_sigterm_reaches_the_previous_handler_and_a_second_signal_stops_at_once() -> None:
    seen: list[int] = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: seen.append(signum))
    try:
        with StopRequest() as stop:
            signal.raise_signal(signal.SIGTERM)
            assert seen == [] and stop.requested()
            signal.raise_signal(signal.SIGTERM)  # asked twice: delivered at once
            assert seen == [signal.SIGTERM]
        with StopRequest() as stop:
            signal.raise_signal(signal.SIGTERM)
            stop.stop()
            assert seen == [signal.SIGTERM] * 2
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_off_a_terminal_progress_is_lines_with_loss_rate_and_eta(caplog) -> None:
    caplog.set_level(logging.INFO, "star_retarget.data.progress")
    progress = StepProgress(4, initial=1, every_s=0.0)  # pytest's stderr is not a terminal
    for loss in (3.0, 2.0, 1.0):
        progress.update({"loss": loss})
    progress.close()
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 3
    assert lines[0].startswith("train: step 2/4 (50.0 %), loss 3, ")
    assert lines[-1].startswith("train: step 4/4 (100.0 %), loss 1, ")
    assert all(" steps/s, ETA " in line for line in lines)
    assert lines[-1].endswith("ETA 0 s")


def test_progress_counts_several_steps_at_once_and_prints_counts_whole(caplog) -> None:
    caplog.set_level(logging.INFO, "star_retarget.data.progress")
    progress = StepProgress(2500, desc="retarget", every_s=0.0, unit="clip")
    progress.update({"skipped": 1234}, count=2000)
    progress.update({"skipped": 1234, "failed": 3}, count=500)
    progress.close()
    lines = [r.getMessage() for r in caplog.records]
    assert lines[0].startswith("retarget: clip 2000/2500 (80.0 %), skipped 1234, ")
    assert lines[1].startswith("retarget: clip 2500/2500 (100.0 %), skipped 1234, failed 3, ")


def test_track_yields_every_item_and_says_how_many(caplog) -> None:
    caplog.set_level(logging.INFO, "star_retarget.data.progress")
    assert list(track([1, 2, 3], "encode clips", "clip")) == [1, 2, 3]
    lines = [r.getMessage() for r in caplog.records]
    assert lines[0] == "encode clips: 3 clips"
    assert lines[-1].startswith("encode clips: clip 3/3 (100.0 %), ")


@pytest.mark.slow
def test_ctrl_c_in_the_first_epoch_writes_a_state_that_resumes_the_same_curve(
    tmp_path: Path, shared_data: Path, monkeypatch, caplog, python_sigint
) -> None:
    caplog.set_level(logging.INFO, "star_retarget.train")
    config = _config(shared_data, model=ModelConfig(), checkpoint_every=100)  # no regular save
    train(config, tmp_path / "whole")
    assert caplog.records[0].getMessage().startswith("train: reading the training set from ")
    calls = []
    real_loss = loop.retarget_loss

    def interrupted_loss(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:  # Ctrl-C in the middle of step 0 of the first epoch (2 steps)
            signal.raise_signal(signal.SIGINT)
        return real_loss(*args, **kwargs)

    monkeypatch.setattr(loop, "retarget_loss", interrupted_loss)
    with pytest.raises(KeyboardInterrupt):
        train(config, tmp_path / "cut")
    assert (tmp_path / "cut" / "last.safetensors").is_file()
    assert len(_log(tmp_path / "cut" / "log.csv")) == 1  # step 0 finished, then it stopped
    monkeypatch.setattr(loop, "retarget_loss", real_loss)
    train(replace(config), tmp_path / "cut", resume=True)
    assert _log(tmp_path / "cut" / "log.csv") == _log(tmp_path / "whole" / "log.csv")
