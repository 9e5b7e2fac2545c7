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
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from torch import Tensor
from tqdm.contrib.logging import logging_redirect_tqdm

from ..config import config_from_dict
from ..core import CANONICAL_PARENTS, CURVATURE_JOINTS
from ..data.build import descriptor_index
from ..data.clips import training_set
from ..data.progress import StepProgress
from ..data.protocol import DEFAULT_BENCHMARK, load_benchmark
from ..data.scoring import PenetrationScorer
from ..data.training import TrainBatch, TrainingData
from ..errors import StarError, StarInputError
from ..geometry import forward_kinematics
from ..io import atomic_write, check_run_folder, remove_stale_temporaries
from ..losses import TERMS, retarget_loss
from ..metrics import joint_curvature
from ..model.file import load_pct, save_model
from ..model.pct import PCT, random_pct
from ..model.star import StarNet
from .checkpoint import load_training_state, save_training_state
from .config import TrainConfig
from .curves import plot_curves
from .stop import StopRequest
from .warm_start import warm_start

__all__ = ["Run", "lr_at", "train", "train_step"]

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
    # Measured with 2 torchrun processes on 2 cores without bfloat16 units: 5.3 s per step
    # with bfloat16 products against 1.1 s in float32; on a CPU with AMX, 0.83 x float32.
    if config.matmul != "bfloat16" or device.type != "cpu":
        return
    if not (torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported()):
        log.warning(
            "matmul=bfloat16 on a CPU without bfloat16 matrix units: the "
            "products are emulated, several times slower than float32 here"
        )


def _pct(config: TrainConfig) -> tuple[PCT | None, dict[str, str]]:
    if config.model.shape_encoder == "descriptor":
        try:
            size = len(descriptor_index(config.model.descriptor_features))
        except ValueError as err:
            raise StarInputError("model.descriptor_features", str(err)) from err
        if config.model.shape_feature_dim != size:
            raise StarInputError(
                "model.shape_feature_dim",
                f"the build descriptor has {size} values, got {config.model.shape_feature_dim}",
            )
        return None, {"weights": "none", "shape_code": "build descriptor"}
    if config.pct == "random":
        return random_pct(config.seed), {"weights": "random", "seed": str(config.seed)}
    return load_pct(config.pct)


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


@dataclass
class Run:
    """What one training run holds between steps.

    Attributes:
        config: the run's settings.
        data: the training set's tensors, shape codes and L_lp samples.
        net: the network (the unwrapped module under DDP).
        model: what the step calls: ``net``, or its DDP wrapper.
        optimizer, scheduler: Adam and the per-step MultiStepLR of Decision 7.
        generator: draws the global batches, the same on every process.
        steps_per_epoch, total_steps: the schedule.
        step: the next step's index; best_score: the lowest validation score so far.
        rank, world: this process and the process count (0, 1 without torchrun).
    """

    config: TrainConfig
    data: TrainingData
    net: StarNet
    model: torch.nn.Module
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler
    generator: torch.Generator
    steps_per_epoch: int
    total_steps: int
    step: int = 0
    best_score: float | None = None
    rank: int = 0
    world: int = 1

    @property
    def state(self) -> dict[str, Any]:
        """The loop state a resume checkpoint and a model card record."""
        return {"step": self.step, "best_score": self.best_score}

    def card(self) -> dict[str, Any]:
        return {"config": asdict(self.config), "step": self.step, "best": self.best_score}


def train_step(run: Run, batch: TrainBatch) -> tuple[Tensor, dict[str, Tensor]]:
    """One optimisation step on a global batch (Decision 7), and ``run.step`` advanced.

    This process's share of the batch (``_share``) goes through the network; L_all
    (``losses.retarget_loss``), backward, the gradient clipped to ``grad_clip``, Adam and
    the learning-rate schedule. Under DDP the gradients are averaged over the processes.

    Returns:
        (L_all, its terms by short name), detached from the graph.
    """
    device = next(run.net.parameters()).device
    if run.rank:
        torch.manual_seed(_dropout_seed(run.config.seed, run.rank, run.step))
    mine = _share(batch.mesh, run.rank, run.world)
    batch = batch.to(device)
    source = batch.source
    q_a = source.rotations[mine]
    q_b = run.model(q_a, batch.shape_a, batch.shape_b, source.mask[mine], mine.to(device))
    loss, terms = retarget_loss(
        run.config.losses,
        q_b,
        q_a,
        batch.target_offsets[mine],
        source.offsets[mine],
        source.local_positions[mine],
        run.data.penetration_groups(batch, mine, device),
        source.mask[mine],
        batch.is_self[mine],
    )
    run.optimizer.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(run.net.parameters(), run.config.grad_clip)
    run.optimizer.step()
    run.scheduler.step()
    run.step += 1
    return loss.detach(), {k: v.detach() for k, v in terms.items()}


def _batches(run: Run, stop: int) -> Iterator[TrainBatch]:
    """The global batches of steps ``run.step`` .. ``stop - 1``, one per step."""
    config, data = run.config, run.data
    for step in range(run.step, stop):
        if step % run.steps_per_epoch == 0 or not data.samples:
            # Decision 4: L_lp vertices drawn once per epoch; its own seed per epoch, so a
            # resumed run draws the same ones.
            data.resample_limbs(
                torch.Generator().manual_seed(config.seed + step // run.steps_per_epoch)
            )
        yield data.batch(
            run.generator, config.batch_size, config.window_frames, config.self_prob,
            config.lp_frames, config.augment_prob,
        )  # fmt: skip


def _load_data(config: TrainConfig) -> tuple[TrainingData, PCT | None, dict[str, Any]]:
    benchmark = load_benchmark(config.benchmark or DEFAULT_BENCHMARK)
    if not Path(config.data).is_dir():
        raise StarInputError(config.data, "data folder not found (set data: in the config)")
    pct, pct_metadata = _pct(config)
    data = TrainingData(
        training_set(benchmark, config.data, config.validation_fraction),
        pct,
        config.losses,
        config.shape_draws,
        config.max_clips,
        augment_bodies=config.augment_bodies,
        val_bodies=config.val_bodies,
        build_range=config.build_range,
        descriptor_features=config.model.descriptor_features,
    )
    return data, pct, pct_metadata


def _trained_parameters(net: StarNet, prefixes: tuple[str, ...]) -> list[torch.nn.Parameter]:
    """The parameters named by ``prefixes`` (all for ()); the others are frozen."""
    if not prefixes:
        return list(net.parameters())
    named = dict(net.named_parameters())
    if unknown := [p for p in prefixes if not any(n.startswith(p) for n in named)]:
        raise StarError(
            f"train_only names no parameter of this network: {', '.join(unknown)} "
            f"(its parameters start with {', '.join(sorted({n.split('.')[0] for n in named}))})"
        )
    for name, parameter in named.items():
        parameter.requires_grad_(name.startswith(prefixes))
    return [p for p in named.values() if p.requires_grad]


def _start(config: TrainConfig, data: TrainingData, out: Path, resume: bool) -> Run:
    """The network, optimiser and schedule, fresh or from ``OUT/last.safetensors``."""
    rank, world = _world()
    device = _device(config)
    if rank == 0:
        _warn_if_bfloat16_is_emulated(config, device)
    if config.batch_size % world:
        raise StarError(f"batch_size {config.batch_size} does not split over {world} processes")
    net = StarNet(config.model)
    net.set_quat_stats(*data.stats)
    if config.model.shape_encoder == "descriptor":
        net.set_shape_stats(*data.shape_statistics())
    if config.init is not None and not resume:
        fresh = warm_start(net, config.init, data)
        if rank == 0:
            log.info("started from %s; fresh: %s", config.init, ", ".join(fresh) or "nothing")
    net.set_matmul_dtype(torch.bfloat16 if config.matmul == "bfloat16" else None)
    net.to(device)
    trained = _trained_parameters(net, config.train_only)  # frozen before DDP registers them
    model: torch.nn.Module = net
    if world > 1:
        model = torch.nn.parallel.DistributedDataParallel(net)
    steps_per_epoch = math.ceil(len(data.train_clips) / config.batch_size)
    optimizer = torch.optim.Adam(
        trained,
        lr=config.lr,
        betas=config.betas,
        weight_decay=config.weight_decay,
    )
    scheduler = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda step: lr_at(step, steps_per_epoch, config) / config.lr
    )
    generator = torch.Generator().manual_seed(config.seed)  # the global batches: every rank
    run = Run(config, data, net, model, optimizer, scheduler, generator, steps_per_epoch,
              steps_per_epoch * config.epochs, rank=rank, world=world)  # fmt: skip
    if resume:
        last = out / "last.safetensors"
        if not last.is_file():
            raise StarInputError(last, "no checkpoint to resume from")
        state, saved = load_training_state(last, net, optimizer, scheduler, generator)
        if config_from_dict(TrainConfig, saved, str(last)) != config:
            raise StarInputError(
                last, "the config differs from the resumed run's (config.json); use a new --out"
            )
        run.step, run.best_score = state["step"], state["best_score"]
    return run


def _open_run_folder(run: Run, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "config.json", "w") as stream:
        json.dump(asdict(run.config), stream, indent=1)
    _truncate_log(out / "log.csv", run.step)
    _truncate_log(out / "val.csv", run.step)


class _Recorder:
    """Rank 0's side of the loop: the logs, validations, best model and resume checkpoints."""

    def __init__(self, run: Run, out: Path, pct: PCT | None, pct_metadata: dict[str, Any]):
        self.run, self.out, self.pct, self.pct_metadata = run, out, pct, pct_metadata
        self.board = _tensorboard(out)
        self.validate = _Validation(run.data, run.config)

    def step(self, loss: Tensor, terms: dict[str, Tensor], seconds: float) -> dict[str, Any]:
        run, step = self.run, self.run.step - 1
        row = {"step": step, "epoch": step // run.steps_per_epoch,
               "lr": run.scheduler.get_last_lr()[0], "loss": loss.item(),
               **{k: v.item() for k, v in terms.items()}, "seconds": seconds}  # fmt: skip
        _log_rows(self.out / "log.csv", _LOG_COLUMNS, [row])
        if self.board is not None:
            for key in ("loss", *terms):
                self.board.add_scalar(f"loss/{key}", row[key], step)
        if run.step % run.config.val_every == 0 or run.step == run.total_steps:
            self.validation()
        return row

    def validation(self) -> None:
        run = self.run
        scores = self.validate(run.net, run.data, run.config)
        _log_rows(self.out / "val.csv", ("step", "pen_pct", "curv_gap", "score"),
                  [{"step": run.step, **scores}])  # fmt: skip
        if self.board is not None:
            self.board.add_scalar("val/pen_pct", scores["pen_pct"], run.step)
            self.board.add_scalar("val/curv_gap", scores["curv_gap"], run.step)
        log.info("step %d: validation Pen %.2f %%, curvature gap %.3f, score %.3f",
                 run.step, scores["pen_pct"], scores["curv_gap"], scores["score"])  # fmt: skip
        if run.best_score is None or scores["score"] < run.best_score:
            run.best_score = scores["score"]
            self.save_model("best.safetensors")

    def checkpoint(self) -> None:
        run = self.run
        save_training_state(self.out / "last.safetensors", run.net, run.optimizer,
                            run.scheduler, run.state, run.config, run.generator)  # fmt: skip

    def save_model(self, name: str) -> None:
        save_model(self.out / name, self.run.net, self.pct, self.pct_metadata, self.run.card())

    def close(self) -> None:
        self.save_model("model.safetensors")
        plot_curves(self.out)
        if self.board is not None:
            self.board.close()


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
        StarInputError: for missing data, a bad PCT file, a resume checkpoint that does
            not match the config's architecture, or (without ``resume``) an ``out`` that
            already holds files (``io.check_run_folder``).
        StarError: for an impossible setting (CUDA absent, a batch that does not split).
    """
    out = Path(out)
    check_run_folder(out, resume=resume)  # every rank, before any writes (io.output_guard)
    if resume:
        remove_stale_temporaries(out)  # of a checkpoint write that was killed
    torch.manual_seed(config.seed)
    if os.environ.get("RANK", "0") == "0":  # the first line: reading the data takes minutes
        log.info("train: reading the training set from %s", config.data)
    data, pct, pct_metadata = _load_data(config)
    run = _start(config, data, out, resume)
    if run.rank == 0:
        _open_run_folder(run, out)
    recorder = _Recorder(run, out, pct, pct_metadata) if run.rank == 0 else None
    log.info("training on %s, %d process(es): %d clips, %d steps per epoch, %d steps",
             next(run.net.parameters()).device, run.world, len(data.train_clips),
             run.steps_per_epoch, run.total_steps)  # fmt: skip
    stop = run.total_steps if max_steps is None else min(run.total_steps, max_steps)
    if recorder is not None and config.init is not None and run.step == 0:
        recorder.validation()  # the model it starts from: the score the run has to beat
    run.net.train()
    bar = StepProgress(run.total_steps, run.step, enabled=recorder is not None)
    with logging_redirect_tqdm(), StopRequest() as interrupt:
        for batch in _batches(run, stop):
            started = time.perf_counter()
            loss, terms = train_step(run, batch)
            if recorder is not None:
                row = recorder.step(loss, terms, time.perf_counter() - started)
                bar.update({k: row[k] for k in ("loss", *terms)})
                if run.step % config.checkpoint_every == 0 or run.step in (run.total_steps, stop):
                    recorder.checkpoint()
            if interrupt.requested(run.world):  # Ctrl-C or SIGTERM: the resume state first
                if recorder is not None:
                    recorder.checkpoint()
                    log.info("stopped after step %d; --resume continues from %s", run.step,
                             out / "last.safetensors")  # fmt: skip
                bar.close()
                interrupt.stop()
    bar.close()
    if recorder is not None:
        recorder.close()
    if run.world > 1:
        dist.barrier()
    return out / "model.safetensors"
