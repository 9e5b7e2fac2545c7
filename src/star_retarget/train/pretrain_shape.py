"""Self-pretraining of the PCT shape encoder on the procedural shape set (Decision 9).

One story: config, seed, data, model, optimiser, a pure ``lr_at``, the loop, the frozen
encoder written as a versioned safetensors file whose metadata holds the data generator's
seed and the accuracies reached. PCT_Pytorch's recipe (SGD, momentum 0.9, weight decay
5e-4, lr 0.01 on a cosine down to 1e-4, batch 32, its label-smoothed cross entropy) on
a small CPU budget: the epochs are the knob.
"""

from __future__ import annotations

import json
import logging
import math
import platform
import time
from dataclasses import asdict, dataclass
from importlib.metadata import version
from pathlib import Path

import numpy as np
import torch
from torch import Tensor
from torch.nn import functional
from tqdm.contrib.logging import logging_redirect_tqdm

from ..data.progress import StepProgress
from ..model.file import load_pct, save_pct
from ..model.pct import PCT, freeze
from .pretrain_state import (
    PretrainState,
    check_resume_state,
    load_pretrain_state,
    resume_path,
    save_pretrain_state,
)
from .shape_set import CLASS_NAMES, augment, make_shape_set
from .stop import StopRequest

__all__ = [
    "PretrainConfig",
    "lr_at",
    "pretrain_shape",
    "recalibrate_batchnorm",
    "recalibrate_file",
    "smoothed_cross_entropy",
    "write_weights",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PretrainConfig:
    """Everything a pretraining run depends on; stored in the weights' metadata."""

    epochs: int = 2
    batch_size: int = 32  # PCT_Pytorch
    lr: float = 0.01  # PCT_Pytorch: SGD at 100 x its lr argument 1e-4
    min_lr: float = 1e-4  # PCT_Pytorch's cosine floor (eta_min = its lr argument)
    momentum: float = 0.9
    weight_decay: float = 5e-4
    label_smoothing: float = 0.2  # PCT_Pytorch's cal_loss
    train_per_class: int = 16
    val_per_class: int = 4
    seed: int = 0  # the shape generator's seed, and torch's

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "train_per_class", "val_per_class"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")


def lr_at(step: int, total_steps: int, config: PretrainConfig) -> float:
    """Cosine from ``lr`` at step 0 down to ``min_lr`` at ``total_steps``."""
    progress = min(step / max(total_steps, 1), 1.0)
    return config.min_lr + 0.5 * (config.lr - config.min_lr) * (1 + math.cos(math.pi * progress))


def smoothed_cross_entropy(logits: Tensor, labels: Tensor, eps: float) -> Tensor:
    """PCT_Pytorch's ``cal_loss``: 1 - eps on the true class, eps / (n - 1) on each other."""
    n = logits.shape[1]
    one_hot = functional.one_hot(labels, n).to(logits.dtype)
    target = one_hot * (1 - eps) + (1 - one_hot) * eps / (n - 1)
    return -(target * functional.log_softmax(logits, dim=1)).sum(dim=1).mean()


def _accuracy(pct: PCT, points: np.ndarray, labels: np.ndarray, batch_size: int) -> float:
    pct.eval()
    correct = 0
    with torch.no_grad():
        for start in range(0, len(points), batch_size):
            logits = pct(torch.from_numpy(points[start : start + batch_size]))
            correct += int((logits.argmax(1).numpy() == labels[start : start + batch_size]).sum())
    return correct / len(points)


def recalibrate_batchnorm(pct: PCT, points: np.ndarray, batch_size: int) -> None:
    """Recompute every BatchNorm's running statistics for the final weights.

    A short run moves the weights faster than the running averages (momentum 0.1) follow,
    and eval mode then uses statistics of older weights: after the 40 steps of the packaged
    run the network gave one class for every validation shape. As
    ``torch.optim.swa_utils.update_bn``: the cumulative mean over the un-augmented training
    shapes, in batches, weights untouched.
    """
    batches = [
        torch.from_numpy(points[i : i + batch_size]) for i in range(0, len(points), batch_size)
    ]
    with torch.no_grad():
        torch.optim.swa_utils.update_bn(batches, pct)


def write_weights(
    pct: PCT,
    metadata: dict[str, str],
    out: str | Path,
    float32_out: str | Path | None = None,
) -> None:
    """Freeze ``pct`` and write it to ``out`` in float16 (and to ``float32_out`` in float32)."""
    freeze(pct)
    for path, dtype in ((out, torch.float16), (float32_out, torch.float32)):
        if path is not None:
            save_pct(path, pct, metadata, dtype)


def pretrain_shape(
    config: PretrainConfig,
    out: str | Path,
    float32_out: str | Path | None = None,
    resume: bool = False,
) -> dict[str, float]:
    """Pretrain PCT on the shape set and write the frozen float16 encoder to ``out``.

    Ctrl-C or SIGTERM stops after the current step and first writes the resume state
    (``pretrain_state.resume_path(out)``), which ``resume`` continues exactly.

    Args:
        config: the run's settings.
        out: the safetensors file to write (atomically), float16.
        float32_out: where to write the same weights in float32 as well, or None.
        resume: continue the run that was stopped with these settings and this ``out``.
    Returns:
        The final train accuracy (running, on augmented batches), validation accuracy,
        and wall seconds.
    Raises:
        StarInputError: with ``resume``, for a missing state or one of other settings.
    """
    state_file = resume_path(out)
    if resume:
        check_resume_state(state_file)  # before the minutes of making the shape set
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    started = time.perf_counter()
    log.info(
        "pretrain-shape: making the shape set (%d classes, %d + %d shapes each)",
        len(CLASS_NAMES), config.train_per_class, config.val_per_class,
    )  # fmt: skip
    train_points, train_labels = make_shape_set(config.seed, 0, config.train_per_class)
    val_points, val_labels = make_shape_set(config.seed, 1, config.val_per_class)
    log.info(
        "shape set: %d train, %d val samples of %d classes (%.1f s)",
        len(train_points),
        len(val_points),
        len(CLASS_NAMES),
        time.perf_counter() - started,
    )

    pct = PCT()
    optimizer = torch.optim.SGD(
        pct.parameters(), lr=config.lr, momentum=config.momentum, weight_decay=config.weight_decay
    )
    steps_per_epoch = len(train_points) // config.batch_size  # PCT drops the last batch
    total_steps = config.epochs * steps_per_epoch
    step, train_acc = 0, 0.0
    first_epoch, first_batch, correct, seen, order = 0, 0, 0, 0, None
    if resume:
        saved = load_pretrain_state(state_file, pct, optimizer, config)
        rng.bit_generator.state = saved.rng
        step, first_epoch, first_batch = saved.step, saved.epoch, saved.batch
        correct, seen, order = saved.correct, saved.seen, saved.order
        log.info("resumed at step %d of %d (%s)", step, total_steps, state_file)
    progress = StepProgress(total_steps, step, desc="pretrain-shape")
    with logging_redirect_tqdm(), StopRequest() as stop:
        for epoch in range(first_epoch, config.epochs):
            pct.train()
            resumed_here = epoch == first_epoch and order is not None  # mid-epoch, its order
            start = first_batch if resumed_here else 0
            if not resumed_here:
                order, correct, seen = rng.permutation(len(train_points)), 0, 0
            for b in range(start, steps_per_epoch):
                batch = order[b * config.batch_size : (b + 1) * config.batch_size]
                points = torch.from_numpy(augment(train_points[batch], rng))
                labels = torch.from_numpy(train_labels[batch])
                for group in optimizer.param_groups:
                    group["lr"] = lr_at(step, total_steps, config)
                logits = pct(points)
                loss = smoothed_cross_entropy(logits, labels, config.label_smoothing)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                step += 1
                correct += int((logits.argmax(1) == labels).sum())
                seen += len(batch)
                progress.update({"epoch": epoch, "loss": loss.item(), "acc": correct / seen})
                if stop.requested():  # Ctrl-C or SIGTERM: the resume state first
                    position = PretrainState(step, epoch, b + 1, correct, seen, order,
                                             rng.bit_generator.state)  # fmt: skip
                    save_pretrain_state(state_file, pct, optimizer, position, config)
                    log.info("stopped after step %d; --resume continues from %s", step,
                             state_file)  # fmt: skip
                    progress.close()
                    stop.stop()
            train_acc = correct / max(seen, 1)
            log.info("epoch %d: train acc %.3f (running, augmented)", epoch, train_acc)
    progress.close()
    recalibrate_batchnorm(pct, train_points, config.batch_size)
    val_acc = _accuracy(pct, val_points, val_labels, config.batch_size)
    log.info("BatchNorm statistics recomputed; val acc %.3f", val_acc)

    wall_s = time.perf_counter() - started
    metadata = {
        "version": "1",
        "generator_seed": str(config.seed),
        "config": json.dumps(asdict(config)),
        "classes": str(len(CLASS_NAMES)),
        "train_acc": f"{train_acc:.4f}",
        "val_acc": f"{val_acc:.4f}",
        "steps": str(step),
        "wall_s": f"{wall_s:.0f}",
        "machine": f"{platform.machine()} {platform.processor() or ''} "
        f"{torch.get_num_threads()} threads".strip(),
        "torch": torch.__version__,
        "star_version": version("star-retarget"),
    }
    write_weights(pct, metadata, out, float32_out)
    state_file.unlink(missing_ok=True)  # the run is done: nothing left to resume
    return {"train_acc": train_acc, "val_acc": val_acc, "wall_s": wall_s}


def recalibrate_file(
    source: str | Path | None, config: PretrainConfig, out: str | Path
) -> dict[str, str]:
    """Recompute a PCT file's BatchNorm statistics on the shape set; write them to ``out``.

    The packaged ``pct_shape_v1`` was written before ``recalibrate_batchnorm`` existed: its
    eval-mode statistics lag its weights. This redoes only that step (weights untouched) on
    the training shapes of ``config.seed``, and records where the weights came from.

    Args:
        source: a PCT shape-encoder file; None for the packaged one.
        config: its ``seed`` and ``train_per_class`` pick the shapes.
        out: the float16 file to write (atomically).
    Returns:
        The written metadata.
    """
    pct, metadata = load_pct(source)
    points, _ = make_shape_set(config.seed, 0, config.train_per_class)
    recalibrate_batchnorm(pct, points, config.batch_size)
    metadata = {
        **metadata,
        "batchnorm": f"recomputed on {len(points)} shapes of seed {config.seed}",
        "recalibrated_from": str(source or "packaged pct_shape_v1"),
    }
    metadata.pop("dtype", None)
    write_weights(pct, metadata, out)
    return metadata
