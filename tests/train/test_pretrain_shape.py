"""Pretraining pieces of Decision 9: the schedule, PCT's loss, the command line."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from star_retarget.cli import main
from star_retarget.train.pretrain_shape import (
    PretrainConfig,
    lr_at,
    recalibrate_batchnorm,
    smoothed_cross_entropy,
)


def test_cosine_schedule_ends() -> None:
    cfg = PretrainConfig()
    assert lr_at(0, 100, cfg) == pytest.approx(0.01)
    assert lr_at(50, 100, cfg) == pytest.approx((0.01 + 1e-4) / 2)
    assert lr_at(100, 100, cfg) == pytest.approx(1e-4)
    assert all(lr_at(s, 100, cfg) >= lr_at(s + 1, 100, cfg) for s in range(100))


def test_smoothed_cross_entropy_is_pct_cal_loss() -> None:
    logits = torch.tensor([[2.0, 0.0, -1.0]])
    labels = torch.tensor([0])
    log_p = torch.log_softmax(logits, dim=1)[0]
    # PCT_Pytorch cal_loss with eps 0.2, 3 classes: 0.8 on the label, 0.1 on each other.
    expected = -(0.8 * log_p[0] + 0.1 * log_p[1] + 0.1 * log_p[2])
    assert smoothed_cross_entropy(logits, labels, 0.2).item() == pytest.approx(expected.item())
    assert smoothed_cross_entropy(logits, labels, 0.0).item() == pytest.approx(-log_p[0].item())
    assert math.isfinite(smoothed_cross_entropy(torch.randn(4, 40), torch.arange(4), 0.2).item())


def test_config_rejects_zero_epochs() -> None:
    with pytest.raises(ValueError, match="epochs"):
        PretrainConfig(epochs=0)


def test_cli_rejects_bad_epochs(capsys, tmp_path) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["pretrain-shape", "--out", str(tmp_path / "x.safetensors"), "--epochs", "0"])
    assert exit_info.value.code == 2
    assert "must be >= 1" in capsys.readouterr().err


def test_batchnorm_recalibration_gives_the_data_statistics() -> None:
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Flatten(), torch.nn.BatchNorm1d(6)).eval()
    net[1].running_mean.fill_(5.0)  # stale statistics of "older weights"
    points = (np.random.default_rng(0).normal(size=(70, 2, 3)) * 3 + 1).astype(np.float32)
    recalibrate_batchnorm(net, points, batch_size=32)
    flat = torch.from_numpy(points).flatten(1)
    # The cumulative mean of three batch means (32, 32, 6 samples), weighted per batch as
    # update_bn does: close to, not exactly, the mean over all 70 samples.
    batch_means = torch.stack([flat[i : i + 32].mean(0) for i in (0, 32, 64)])
    torch.testing.assert_close(net[1].running_mean, batch_means.mean(0))
    assert not net.training  # the mode is restored


@pytest.mark.slow
def test_ctrl_c_writes_a_state_that_resumes_the_same_run(
    tmp_path, monkeypatch, python_sigint
) -> None:
    # Issue 34: Ctrl-C (and SIGTERM) write a resumable state first; --resume continues the
    # very same run: the same weights bit for bit as a run never stopped.
    import signal

    from safetensors.torch import load_file

    import star_retarget.train.pretrain_shape as pretrain
    from star_retarget.train.pretrain_state import resume_path

    config = PretrainConfig(epochs=2, batch_size=8, train_per_class=1, val_per_class=1)
    pretrain.pretrain_shape(config, tmp_path / "whole.safetensors")  # 5 steps per epoch
    real_loss, calls = pretrain.smoothed_cross_entropy, []

    def interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 7:  # inside step 7 of 10: epoch 1, batch 1
            signal.raise_signal(signal.SIGINT)
        return real_loss(*args, **kwargs)

    monkeypatch.setattr(pretrain, "smoothed_cross_entropy", interrupted)
    out = tmp_path / "cut.safetensors"
    with pytest.raises(KeyboardInterrupt):
        pretrain.pretrain_shape(config, out)
    assert resume_path(out).is_file() and not out.exists()
    monkeypatch.setattr(pretrain, "smoothed_cross_entropy", real_loss)
    pretrain.pretrain_shape(config, out, resume=True)
    assert not resume_path(out).exists()  # done: nothing left to resume
    whole, resumed = load_file(tmp_path / "whole.safetensors"), load_file(out)
    assert whole.keys() == resumed.keys()
    assert all(torch.equal(whole[k], resumed[k]) for k in whole)


def test_resume_without_a_state_is_one_line(tmp_path, capsys) -> None:
    assert main(["pretrain-shape", "--out", str(tmp_path / "p.safetensors"), "--resume"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "p.resume.safetensors: no resume state" in err
