"""``TrainConfig``: everything a training run depends on; stored in every checkpoint (STYLE §7).

Read from YAML by the one config loader (``config.load_config``) with ``--set key=value``
overrides, nested sections included (``--set losses.lambda_lp=30``, ``--set model.dropout=0``).
Presets ship in ``star_retarget/configs`` (Decision 7): ``train_code.yaml`` (the released
code's recipe, default), ``train_paper.yaml`` (the paper's printed λ) and ``train_v2.yaml``.
Their ``losses:`` section names a loss preset (``losses_code.yaml``) or spells the weights out.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from ..config import load_config, preset_names, preset_path
from ..data.build import BuildRange
from ..losses import LossConfig
from ..model.config import ModelConfig

__all__ = ["TrainConfig", "load_train_config"]

MAX_WINDOW_FRAMES = 3600  # a minute at 60 fps; training uses 60


@dataclass(frozen=True)
class TrainConfig:
    """A training run (Decisions 7 and 12); defaults are the `code` preset's."""

    data: str = "../shared/data"  # the shared data folder, relative to the working directory
    benchmark: str | None = None  # the protocol YAML; None: the packaged mixamo_v1.yaml
    losses: LossConfig = field(default_factory=LossConfig)  # defaults: the `code` λ (Decision 7)
    model: ModelConfig = field(default_factory=ModelConfig)
    pct: str | None = None  # frozen PCT weights; None: the packaged ones, "random": seeded init
    init: str | None = None  # a model file (or packaged name) that starts the run (warm_start)
    # The network's parameters the run trains, by name prefix ("gain" trains only a build
    # gain over a frozen network); (): all of them.
    train_only: tuple[str, ...] = ()
    # Shape augmentation (data.build): bodies made from each target's mesh, parts inflated or
    # slimmed along their normals; a cross pair takes one with probability augment_prob.
    augment_bodies: int = 0  # per training target; 0: no augmentation
    augment_prob: float = 0.75
    val_bodies: int = 0  # held-out augmented bodies per target, validation only
    build_range: BuildRange = field(default_factory=BuildRange)
    epochs: int = 50  # Decision 7; one epoch = ceil(training clips / batch_size) steps
    batch_size: int = 16  # the global batch, split over DDP processes
    window_frames: int = 60  # Decision 7
    lr: float = 1e-3
    betas: tuple[float, float] = (0.5, 0.999)
    weight_decay: float = 0.0
    lr_milestones: tuple[int, ...] = (30,)  # epochs; MultiStepLR
    lr_gamma: float = 0.1
    grad_clip: float = 25.0
    self_prob: float = 0.5  # Decision 7: with this probability B := A
    seed: int = 42
    shape_draws: int = 8  # PCT point draws per character, encoded once, one picked per item
    lp_frames: int | None = 8  # frames per item on which L_lp is measured; None: all
    validation_fraction: float = 0.1  # of the SM training clips (Decision 7)
    val_windows: int = 16  # seeded validation windows (clip, start, target)
    val_every: int = 200  # steps between validations (and best checkpoints)
    checkpoint_every: int = 100  # steps between resume checkpoints
    max_clips: int | None = None  # use only the first clips (tests, smoke runs)
    device: Literal["auto", "cpu", "cuda"] = "auto"
    # Precision of the network's linear layers (model.star.Linear); parameters stay float32.
    matmul: Literal["float32", "bfloat16"] = "float32"

    def __post_init__(self) -> None:
        # Upper bounds keep a typo from allocating terabytes or looping for years; each is
        # far above any run this project has made.
        for name, smallest, largest in (
            ("epochs", 1, 100_000), ("batch_size", 1, 4096), ("shape_draws", 1, 64),
            ("val_windows", 1, 4096), ("val_every", 1, 10**9), ("checkpoint_every", 1, 10**9),
            ("augment_bodies", 0, 1000), ("val_bodies", 0, 100),
        ):  # fmt: skip
            if not smallest <= getattr(self, name) <= largest:
                raise ValueError(
                    f"{name} must be in [{smallest}, {largest}], got {getattr(self, name)}"
                )
        if not 3 <= self.window_frames <= MAX_WINDOW_FRAMES:
            raise ValueError(
                f"window_frames must be in [3, {MAX_WINDOW_FRAMES}], got {self.window_frames}"
            )
        if not 0 <= self.seed < 2**32:
            raise ValueError(f"seed must be in [0, 2**32), got {self.seed}")
        if not all(0.0 <= b < 1.0 for b in self.betas):
            raise ValueError(f"betas must be in [0, 1), got {list(self.betas)}")
        if self.weight_decay < 0:
            raise ValueError(f"weight_decay must be >= 0, got {self.weight_decay}")
        if self.lp_frames is not None and not 1 <= self.lp_frames <= self.window_frames:
            raise ValueError(
                f"lp_frames must be in [1, window_frames] or null, got {self.lp_frames}"
            )
        if not 0.0 <= self.self_prob <= 1.0 or not 0.0 <= self.validation_fraction < 1.0:
            raise ValueError("self_prob must be in [0, 1] and validation_fraction in [0, 1)")
        if self.lr <= 0 or self.grad_clip <= 0 or not 0 < self.lr_gamma <= 1:
            raise ValueError("lr and grad_clip must be > 0 and lr_gamma in (0, 1]")
        if not 0 <= self.augment_prob <= 1:
            raise ValueError(f"augment_prob must be in [0, 1], got {self.augment_prob}")
        if self.max_clips is not None and self.max_clips < 1:
            raise ValueError(f"max_clips must be >= 1 or null, got {self.max_clips}")


def load_train_config(path: str | Path, overrides: tuple[str, ...] = ()) -> TrainConfig:
    """A ``TrainConfig`` from a YAML file (or a preset name: ``code``, ``paper``, ``v2``) and
    ``KEY=VALUE`` overrides."""
    path = Path(path)
    if not path.suffix and str(path) in preset_names("train"):
        path = preset_path("train", str(path))
    return load_config(TrainConfig, path, overrides)
