"""The training loop of STaR (Decisions 3, 7, 9, 12), as one story (STYLE §8).

seed -> data (the Decision 12 training set, frozen shape features, quaternion statistics)
-> model (fresh, or ``resume`` from ``OUT/last.safetensors``) -> optimiser and schedule ->
loop: a global batch, the network, L_all (``losses.retarget_loss``), backward, clip, step;
a validation every ``val_every`` steps (Pen + curvature, Decision 7's selection rule) and a
resume checkpoint every ``checkpoint_every`` steps.

Several processes: run under ``torchrun`` (DDP, gloo on the CPU, NCCL on CUDA). Every process
draws the same global batch from the same generator and takes its own share (``_share``); the shape
encoder runs on the whole batch (``StarNet``'s ``shape_index``), so BatchNorm sees what one
process would see, and DDP's mean of the gradients equals one process's gradient of the
global batch. Rank 0 alone logs and writes files.

Outputs in ``OUT``: ``config.json``, ``log.csv`` (one row per step: every loss term, lr,
seconds), ``val.csv``, ``last.safetensors`` (resume), ``best.safetensors`` and
``model.safetensors`` (the best and the final network as model files, ``checkpoint``),
``curves.png`` (``curves``), TensorBoard scalars under ``OUT/tb`` when tensorboard is
installed (``pip install 'star-retarget[train]'``).
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import time
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from torch import Tensor
from tqdm.contrib.logging import logging_redirect_tqdm

from ..config import config_from_dict
from ..core import CANONICAL_PARENTS, CURVATURE_JOINTS
from ..data.build import BUILD_FEATURES
from ..data.clips import training_set
from ..data.protocol import DEFAULT_BENCHMARK, load_benchmark
from ..data.scoring import PenetrationScorer
from ..errors import StarError, StarInputError
from ..geometry import forward_kinematics
from ..io import atomic_write
from ..losses import TERMS, loss_preset, retarget_loss
from ..metrics import joint_curvature
from ..model.pct import PCT, load_pct, random_pct
from ..model.star import StarNet
from .checkpoint import load_training_state, save_model, save_training_state
from .config import TrainConfig
from .curves import plot_curves
from .data import TrainBatch, TrainingData
from .progress import StepProgress
from .stop import StopRequest

__all__ = ["lr_at", "train"]

log = logging.getLogger(__name__)

_LOG_COLUMNS = ("step", "epoch", "lr", "loss", *TERMS, "seconds")


def lr_at(step: int, steps_per_epoch: int, config: TrainConfig) -> float:
    """The learning rate of a step: MultiStepLR over epochs (Decision 7)."""
    epoch = step // steps_per_epoch
    return config.lr * config.lr_gamma ** sum(epoch >= m for m in config.lr_milestones)


def _device(config: TrainConfig) -> torch.device:
    if config.device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if config.device == "cuda" and not torch.cuda.is_available():
        raise StarError("device 'cuda' asked for, but torch sees no CUDA device")
    return torch.device(config.device)


def _warn_if_bfloat16_is_emulated(config: TrainConfig, device: torch.device) -> None:
    # Measured on a 2-core AVX2-only CPU (AMD EPYC), 2 torchrun processes: 5.3 s per step
    # with bfloat16 products against 1.1 s in float32; on a CPU with AMX, 0.83 x float32.
    if config.matmul != "bfloat16" or device.type != "cpu":
        return
    if not (torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported()):
        log.warning(
            "matmul=bfloat16 on a CPU without bfloat16 units (AVX512-BF16 or AMX): the "
            "products are emulated, several times slower than float32 here"
        )


def _pct(config: TrainConfig) -> tuple[PCT | None, dict[str, str]]:
    if config.model.shape_encoder == "descriptor":
        if config.model.shape_feature_dim != len(BUILD_FEATURES):
            raise StarInputError(
                "model.shape_feature_dim",
                f"the build descriptor has {len(BUILD_FEATURES)} values, "
                f"got {config.model.shape_feature_dim}",
            )
        return None, {"weights": "none", "shape_code": "build descriptor"}
    if config.pct == "random":
        return random_pct(config.seed), {"weights": "random", "seed": str(config.seed)}
    try:
        return load_pct(config.pct)
    except ValueError as err:
        raise StarInputError(config.pct or "<packaged PCT>", str(err)) from err


def _world() -> tuple[int, int]:
    """(rank, world size) of a torchrun launch, (0, 1) otherwise; starts the process group."""
    if "WORLD_SIZE" not in os.environ or int(os.environ["WORLD_SIZE"]) == 1:
        return 0, 1
    if not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    return dist.get_rank(), dist.get_world_size()


def _dropout_seed(seed: int, rank: int, step: int) -> int:
    """The seed of rank > 0's dropout masks at ``step``.

    Each rank drops out its own share of the batch; with one seed on every rank, the k-th
    items of two shares would get the same masks. Rank 0 keeps ``config.seed``'s stream, so a
    1-process run is unchanged and resumes from the checkpoint's RNG state; the other ranks
    reseed every step from (seed, rank, step), so a resumed run draws their masks again
    without every rank's RNG state in the checkpoint.
    """
    return ((seed * 1_000_003 + rank) * 1_000_003 + step) % 2**63


def _share(mesh: Tensor, rank: int, world: int) -> Tensor:
    """This process's items of a batch whose items have L_lp meshes ``mesh`` (-1: none).

    Every process gets batch / world items, and as even a share of the items with a mesh as
    the batch allows: L_lp is most of the per-item cost beside the network, and each step
    waits for the slowest process. One process takes the batch in order.
    """
    if world == 1:
        return torch.arange(len(mesh))
    dealt = torch.argsort((mesh < 0).to(torch.int8), stable=True)  # mesh items first
    return dealt[rank::world].sort().values


class _Validation:
    """Decision 7's validation: Pen + 0.02 · mean_j |curv_ret − curv_src| over fixed windows.

    Windows are drawn once with their own seed: a clip of the validation split, a random
    start, a random validation body (a seen target, or one of the held-out augmented bodies
    made from one; gamma_B its npz skeleton), so every evaluation scores the same retargetings.
    """

    def __init__(self, data: TrainingData, config: TrainConfig) -> None:
        generator = torch.Generator().manual_seed(config.seed + 1)
        self.items = []
        clips = data.validation_clips or data.train_clips
        for i in range(config.val_windows):
            clip = clips[i % len(clips)]
            tensors = data.clips[clip.path]
            start = int(torch.randint(max(1, tensors.num_frames - config.window_frames), (),
                                      generator=generator))  # fmt: skip
            bodies = data.validation_bodies
            target = bodies[int(torch.randint(len(bodies), (), generator=generator))]
            self.items.append((clip, start, target))
        self.scorers = {b: PenetrationScorer(data.meshes[b]) for _, _, b in self.items}

    @torch.no_grad()
    def __call__(self, net: StarNet, data: TrainingData, config: TrainConfig) -> dict[str, float]:
        net.eval()
        pens, gaps = [], []
        for clip, start, target in self.items:
            window = data.clips[clip.path].window(start, config.window_frames)
            q_a = window.rotations.float()[None]
            shape_a = data.source_shape(clip, 0)[None]
            shape_b = data.shapes[target, 0][None]
            q_b = net(q_a, shape_a, shape_b)[0]
            offsets = data.target_offsets[target]
            pens.append(float(self.scorers[target](q_b, offsets).mean()))
            _, local_b = forward_kinematics(q_b.double(), offsets.double(), CANONICAL_PARENTS)
            curv_b = joint_curvature(local_b, 60.0)[list(CURVATURE_JOINTS)]
            curv_a = joint_curvature(window.local_positions, 60.0)[list(CURVATURE_JOINTS)]
            gaps.append(float((curv_b - curv_a).abs().mean()))
        net.train()
        pen = 100.0 * sum(pens) / len(pens)
        gap = sum(gaps) / len(gaps)
        return {"pen_pct": pen, "curv_gap": gap, "score": pen + 0.02 * gap}


def _log_rows(path: Path, columns: tuple[str, ...], rows: list[dict[str, Any]]) -> None:
    new = not path.exists()
    with path.open("a", newline="", encoding="utf-8") as stream:
        writer = csv.DictWriter(stream, fieldnames=columns, extrasaction="ignore")
        if new:
            writer.writeheader()
        writer.writerows(rows)


def _truncate_log(path: Path, step: int) -> None:
    """Drop rows after ``step`` (a resumed run continues the curve from its checkpoint)."""
    if not path.exists():
        return
    with path.open(newline="", encoding="utf-8") as stream:
        rows = list(csv.DictReader(stream))
        columns = tuple(rows[0]) if rows else ()
    with atomic_write(path, "w") as stream:
        writer = csv.DictWriter(stream, fieldnames=columns)
        writer.writeheader()
        writer.writerows(r for r in rows if int(r["step"]) < step)


def _tensorboard(out: Path) -> Any:
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # the optional extra [train] is not installed
        return None
    return SummaryWriter(str(out / "tb"))


def train(
    config: TrainConfig,
    out: str | os.PathLike,
    resume: bool = False,
    max_steps: int | None = None,
) -> Path:
    """Train STaR; returns the final model file ``OUT/model.safetensors``.

    Args:
        config: the run.
        out: the run folder.
        resume: continue from ``OUT/last.safetensors``.
        max_steps: stop after this global step (as an interruption would, after writing a
            resume checkpoint); None runs to the end of the schedule.

    Raises:
        StarInputError: for missing data, a bad PCT file, or a resume checkpoint that does
            not match the config's architecture.
        StarError: for an impossible setting (CUDA absent, a batch that does not split).
    """
    out = Path(out)
    rank, world = _world()
    device = _device(config)
    if rank == 0:
        _warn_if_bfloat16_is_emulated(config, device)
    torch.manual_seed(config.seed)
    generator = torch.Generator().manual_seed(config.seed)  # the global batches: every rank

    if rank == 0:  # the first line: reading and encoding the data takes minutes
        log.info("train: reading the training set from %s", config.data)
    benchmark = load_benchmark(config.benchmark or DEFAULT_BENCHMARK)
    if not Path(config.data).is_dir():
        raise StarInputError(config.data, "data folder not found (set data: in the config)")
    losses = loss_preset(config.losses)
    pct, pct_metadata = _pct(config)
    data = TrainingData(
        training_set(benchmark, config.data, config.validation_fraction),
        pct,
        losses,
        config.shape_draws,
        config.max_clips,
        augment_bodies=config.augment_bodies,
        val_bodies=config.val_bodies,
        build_range=config.build_range,
    )
    steps_per_epoch = math.ceil(len(data.train_clips) / config.batch_size)
    total_steps = steps_per_epoch * config.epochs

    net = StarNet(config.model)
    net.set_quat_stats(*data.stats)
    if config.model.shape_encoder == "descriptor":
        net.set_shape_stats(*data.shape_statistics())
    net.set_matmul_dtype(torch.bfloat16 if config.matmul == "bfloat16" else None)
    net.to(device)
    model: torch.nn.Module = net
    if world > 1:
        model = torch.nn.parallel.DistributedDataParallel(net)
    optimizer = torch.optim.Adam(
        net.parameters(), lr=config.lr, betas=config.betas, weight_decay=config.weight_decay
    )
    scheduler = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda step: lr_at(step, steps_per_epoch, config) / config.lr
    )
    state: dict[str, Any] = {"step": 0, "best_score": None}
    if resume:
        last = out / "last.safetensors"
        if not last.is_file():
            raise StarInputError(last, "no checkpoint to resume from")
        state, saved = load_training_state(last, net, optimizer, scheduler, generator)
        if config_from_dict(TrainConfig, saved, str(last)) != config:
            raise StarInputError(
                last, "the config differs from the resumed run's (config.json); use a new --out"
            )
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        with atomic_write(out / "config.json", "w") as stream:
            json.dump(asdict(config), stream, indent=1)
        _truncate_log(out / "log.csv", state["step"])
        _truncate_log(out / "val.csv", state["step"])
    board = _tensorboard(out) if rank == 0 else None
    validate = _Validation(data, config)
    if config.batch_size % world:
        raise StarError(f"batch_size {config.batch_size} does not split over {world} processes")
    info = f"{len(data.train_clips)} clips, {steps_per_epoch} steps per epoch, {total_steps} steps"
    log.info("training on %s, %d process(es): %s", device, world, info)

    def card() -> dict[str, Any]:
        return {"config": asdict(config), "step": state["step"], "best": state["best_score"]}

    def batches() -> Iterator[tuple[int, TrainBatch]]:
        stop = total_steps if max_steps is None else min(total_steps, max_steps)
        for step in range(state["step"], stop):
            if step % steps_per_epoch == 0 or not data.samples:
                # Decision 4: L_lp vertices drawn once per epoch; its own seed per epoch, so a
                # resumed run draws the same ones.
                data.resample_limbs(
                    torch.Generator().manual_seed(config.seed + step // steps_per_epoch)
                )
            yield step, data.batch(
                generator, config.batch_size, config.window_frames, config.self_prob,
                config.lp_frames, config.augment_prob,
            )  # fmt: skip

    net.train()
    bar = StepProgress(total_steps, state["step"], enabled=rank == 0)
    with logging_redirect_tqdm(), StopRequest() as stop:
        for step, batch in batches():
            started = time.perf_counter()
            if rank:
                torch.manual_seed(_dropout_seed(config.seed, rank, step))
            mine = _share(batch.mesh, rank, world)
            batch = batch.to(device)
            source = batch.source
            q_a = source.rotations[mine]
            q_b = model(q_a, batch.shape_a, batch.shape_b, source.mask[mine], mine.to(device))
            loss, terms = retarget_loss(
                losses,
                q_b,
                q_a,
                batch.target_offsets[mine],
                source.offsets[mine],
                source.local_positions[mine],
                data.penetration_groups(batch, mine, device),
                source.mask[mine],
                batch.is_self[mine],
            )
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), config.grad_clip)
            optimizer.step()
            scheduler.step()
            state["step"] = step + 1
            if rank != 0:
                if stop.requested(world):  # every rank asks, after the same step
                    stop.stop()
                continue
            row = {"step": step, "epoch": step // steps_per_epoch, "lr": scheduler.get_last_lr()[0],
                   "loss": loss.item(), **{k: v.item() for k, v in terms.items()},
                   "seconds": time.perf_counter() - started}  # fmt: skip
            _log_rows(out / "log.csv", _LOG_COLUMNS, [row])
            if board is not None:
                for key in ("loss", *terms):
                    board.add_scalar(f"loss/{key}", row[key], step)
            bar.update({k: row[k] for k in ("loss", *terms)})
            if state["step"] % config.val_every == 0 or state["step"] == total_steps:
                scores = validate(net, data, config)
                _log_rows(out / "val.csv", ("step", "pen_pct", "curv_gap", "score"),
                          [{"step": state["step"], **scores}])  # fmt: skip
                if board is not None:
                    board.add_scalar("val/pen_pct", scores["pen_pct"], state["step"])
                    board.add_scalar("val/curv_gap", scores["curv_gap"], state["step"])
                log.info(
                    "step %d: validation Pen %.2f %%, curvature gap %.3f, score %.3f",
                    state["step"],
                    scores["pen_pct"],
                    scores["curv_gap"],
                    scores["score"],
                )
                if state["best_score"] is None or scores["score"] < state["best_score"]:
                    state["best_score"] = scores["score"]
                    save_model(out / "best.safetensors", net, pct, pct_metadata, card())
            if state["step"] % config.checkpoint_every == 0 or state["step"] in (
                total_steps,
                max_steps,
            ):
                save_training_state(out / "last.safetensors", net, optimizer, scheduler, state,
                                    config, generator)  # fmt: skip
            if stop.requested(world):  # Ctrl-C or SIGTERM: the resume state first
                save_training_state(out / "last.safetensors", net, optimizer, scheduler, state,
                                    config, generator)  # fmt: skip
                log.info("stopped after step %d; --resume continues from %s", state["step"],
                         out / "last.safetensors")  # fmt: skip
                bar.close()
                stop.stop()
    bar.close()
    if rank == 0:
        save_model(out / "model.safetensors", net, pct, pct_metadata, card())
        plot_curves(out)
        if board is not None:
            board.close()
    if world > 1:
        dist.barrier()
    return out / "model.safetensors"
