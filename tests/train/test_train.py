"""star train on tiny runs of real clips: the Decision 12 split, overfitting one batch,
save -> load, resume on the same curve, DDP against one process, bad checkpoints."""

from __future__ import annotations

import csv
import json
import os
import statistics
import subprocess
import sys
from dataclasses import asdict, replace
from pathlib import Path

import pytest
import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from star_retarget.cli import main
from star_retarget.data.clips import training_set
from star_retarget.data.protocol import load_benchmark
from star_retarget.data.training import TrainingData
from star_retarget.errors import StarError, StarInputError
from star_retarget.losses import LossConfig, loss_preset, retarget_loss
from star_retarget.model import load_model, save_model
from star_retarget.model.config import ModelConfig
from star_retarget.model.pct import random_pct
from star_retarget.model.star import Dropout, StarNet
from star_retarget.train import TrainConfig, loop, train


def _config(shared_data: Path, **changes) -> TrainConfig:
    tiny = TrainConfig(
        data=str(shared_data),
        pct="random",
        epochs=2,
        batch_size=4,
        window_frames=12,
        lp_frames=4,
        shape_draws=1,
        max_clips=8,  # 2 steps per epoch
        val_windows=2,
        val_every=2,
        checkpoint_every=1,
        model=ModelConfig(dropout=0.0),
    )
    return replace(tiny, **changes)


def test_training_never_sees_an_unseen_motion_or_character(shared_data: Path) -> None:
    benchmark = load_benchmark()
    split = training_set(benchmark, shared_data)
    clips = split.train + split.validation
    unseen_chars = set(benchmark.unseen_characters)
    assert {p.stem for p in split.targets} == set(benchmark.seen_characters)
    for clip in clips:
        motion_set = next(
            m for m in benchmark.motion_sets.values() if clip.path.parent.parent.name in m.dir
        )
        assert not motion_set.is_unseen(clip.path.name.removesuffix(".bvh.gz")), clip.path
        assert clip.character is None or clip.character.stem not in unseen_chars, clip.path
        assert clip.rig not in ("Ortiz", "Sporty_Granny")  # UC rigs are test-only sources
    assert not set(split.train) & set(split.validation)
    assert len(clips) == 603 and len(split.validation) == 60  # measured on the shared data


def test_augmented_bodies_are_drawn_per_item_and_validation_bodies_never_trained_on(
    shared_data: Path,
) -> None:
    split = training_set(load_benchmark(), shared_data)
    data = TrainingData(split, None, loss_preset("code"), max_clips=8, augment_bodies=3,
                        val_bodies=1)  # fmt: skip
    targets, trained = data.num_targets, data.num_training_bodies
    assert trained == len(split.targets) + 3 * targets
    assert len(data.meshes) == trained + targets  # the held-out bodies come last
    held_out = set(data.validation_bodies) - set(range(targets))
    assert held_out == set(range(trained, trained + targets))
    # Every body has its own build; an augmented body keeps its character's skeleton.
    codes = data.shapes[:, 0]
    assert len({tuple(c.tolist()) for c in codes}) == len(codes)
    for body, origin in enumerate(data.origin):
        assert torch.equal(data.mesh_offsets[body], data.mesh_offsets[origin])
    data.resample_limbs(torch.Generator().manual_seed(0))
    assert len(data.samples) == trained
    generator = torch.Generator().manual_seed(1)
    seen = set()
    for _ in range(20):
        batch = data.batch(generator, 8, 12, 0.0, None, augment_prob=1.0)
        seen |= set(batch.mesh.tolist())
    assert seen <= set(range(targets, trained)) and len(seen) > targets
    plain = data.batch(torch.Generator().manual_seed(1), 8, 12, 0.0, None, augment_prob=0.0)
    assert set(plain.mesh.tolist()) <= set(range(targets))


def test_pct_codes_of_augmented_bodies_stack_with_the_originals_draws(shared_data: Path) -> None:
    split = training_set(load_benchmark(), shared_data)
    data = TrainingData(split, random_pct(0), loss_preset("code"), shape_draws=2, max_clips=2,
                        augment_bodies=1)  # fmt: skip
    assert data.shapes.shape == (len(data.meshes), 2, 1024)
    augmented = data.augmented_bodies[0][0]
    assert torch.equal(data.shapes[augmented, 0], data.shapes[augmented, 1])
    assert not torch.equal(data.shapes[0, 0], data.shapes[0, 1])  # two draws of an original


# Slow job: the loss this test settles at depends on the CPU's float rounding path (9.65 on
# an AVX-512 machine, 10.8 on an AVX2 one, against Copy's 13.1), so it can fail by machine.
@pytest.mark.slow
def test_a_tiny_network_overfits_one_batch(shared_data: Path) -> None:
    torch.manual_seed(0)
    config = TrainConfig(model=ModelConfig(dropout=0.0), grad_clip=1e9)
    data = TrainingData(
        training_set(load_benchmark(), shared_data), random_pct(0), config.losses, 1, max_clips=4
    )
    data.resample_limbs(torch.Generator().manual_seed(0))
    batch = data.batch(torch.Generator().manual_seed(0), 4, 16, 0.5, 4)
    net = StarNet(config.model)
    net.set_quat_stats(*data.stats)
    optimizer = torch.optim.Adam(net.parameters(), lr=2e-3, betas=(0.5, 0.999))
    # At a constant rate the loss still jumps by several units in the last steps; decayed to
    # zero it settles.
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, 150)
    run = loop.Run(config, data, net, net, optimizer, schedule, torch.Generator(), 1, 150)
    history = [loop.train_step(run, batch)[0].item() for _ in range(150)]
    assert run.step == 150
    copy, _ = retarget_loss(
        config.losses, batch.source.rotations, batch.source.rotations, batch.target_offsets,
        batch.source.offsets, batch.source.local_positions,
        data.penetration_groups(batch, torch.arange(4), "cpu"), batch.source.mask, batch.is_self,
    )  # fmt: skip
    settled = statistics.median(history[-20:])
    assert settled < 0.2 * history[0] and settled < copy.item()


def test_model_file_round_trip_is_bit_exact_and_bad_files_are_one_line(tmp_path: Path) -> None:
    torch.manual_seed(0)
    net = StarNet(ModelConfig()).eval()
    pct = random_pct(0)
    save_model(tmp_path / "m.safetensors", net, pct, {"weights": "random"}, {"note": "test"})
    loaded = load_model(tmp_path / "m.safetensors")
    q = torch.nn.functional.normalize(torch.randn(2, 5, 22, 4), dim=-1)
    shape = torch.randn(2, 1024)
    assert torch.equal(loaded.net(q, shape, shape), net(q, shape, shape))
    assert loaded.metadata["card"] == {"note": "test"}
    blob = (tmp_path / "m.safetensors").read_bytes()
    (tmp_path / "cut.safetensors").write_bytes(blob[: len(blob) // 2])
    (tmp_path / "junk.safetensors").write_bytes(b"not a checkpoint")
    for name in ("cut", "junk"):
        with pytest.raises(StarInputError, match="not a readable safetensors file"):
            load_model(tmp_path / f"{name}.safetensors")
    # Weights of a narrower network under the default network's config.
    other = StarNet(ModelConfig(hidden_channels=32))
    save_model(tmp_path / "other.safetensors", other, pct, {}, {})
    with safe_open(str(tmp_path / "other.safetensors"), framework="pt") as f:
        metadata = f.metadata()
    metadata["model_config"] = json.dumps(asdict(ModelConfig()))
    tensors = load_file(tmp_path / "other.safetensors")
    save_file(tensors, tmp_path / "mismatch.safetensors", metadata)
    with pytest.raises(StarInputError, match="do not fit the network"):
        load_model(tmp_path / "mismatch.safetensors")


def test_a_descriptor_model_file_carries_no_pct_and_round_trips(tmp_path: Path) -> None:
    torch.manual_seed(0)
    net = StarNet(ModelConfig(shape_encoder="descriptor", shape_feature_dim=11)).eval()
    net.set_shape_stats(torch.full((11,), 0.1), torch.full((11,), 0.02))
    save_model(tmp_path / "d.safetensors", net, None, {"weights": "none"}, {})
    loaded = load_model(tmp_path / "d.safetensors")
    assert loaded.pct is None
    assert not any(k.startswith("pct.") for k in load_file(tmp_path / "d.safetensors"))
    q = torch.nn.functional.normalize(torch.randn(2, 5, 22, 4), dim=-1)
    shape = torch.rand(2, 11) * 0.2
    assert torch.equal(loaded.net(q, shape, shape), net(q, shape, shape))


def test_bad_checkpoint_through_the_cli_is_one_line(tmp_path: Path, capsys, shared_data) -> None:
    (tmp_path / "bad.safetensors").write_bytes(b"\x00" * 100)
    clip = shared_data / "mixamo" / "motions" / "san" / "Kaya" / "Baseball Pitching.bvh.gz"
    kaya = shared_data / "mixamo" / "characters" / "Kaya.npz"
    out, bad = tmp_path / "o.bvh", tmp_path / "bad.safetensors"
    code = main(["retarget", str(clip), "--target", str(kaya), "-o", str(out),
                 "--method", "star", "--checkpoint", str(bad)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and "bad.safetensors: not a readable" in err
    assert not (tmp_path / "o.bvh").exists()


def _log(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as stream:
        return [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(stream)]


@pytest.mark.slow
def test_resume_continues_the_same_loss_curve(tmp_path: Path, shared_data: Path) -> None:
    config = _config(shared_data, model=ModelConfig())  # dropout on: its RNG is resumed too
    train(config, tmp_path / "whole")
    train(config, tmp_path / "cut", max_steps=2)
    assert len(_log(tmp_path / "cut" / "log.csv")) == 2
    train(config, tmp_path / "cut", resume=True)
    assert _log(tmp_path / "cut" / "log.csv") == _log(tmp_path / "whole" / "log.csv")
    with pytest.raises(StarInputError, match="config differs"):
        train(replace(config, lr=0.5), tmp_path / "cut", resume=True)


@pytest.mark.parametrize("world", [2, 4])
def test_ddp_processes_share_the_l_lp_items_evenly(world: int) -> None:
    generator = torch.Generator().manual_seed(3)
    for _ in range(20):
        mesh = torch.randint(-3, 5, (16,), generator=generator).clamp_min(-1)  # ~1/2 without
        shares = [loop._share(mesh, rank, world) for rank in range(world)]
        assert torch.equal(torch.cat(shares).sort().values, torch.arange(16))  # a partition
        assert {len(share) for share in shares} == {16 // world}
        with_mesh = [int((mesh[share] >= 0).sum()) for share in shares]
        assert max(with_mesh) - min(with_mesh) <= 1
    assert torch.equal(loop._share(mesh, 0, 1), torch.arange(16))  # one process: in order


@pytest.mark.parametrize("native", [False, True])
def test_bfloat16_products_warn_only_where_the_cpu_emulates_them(
    native: bool, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: native)
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: False)
    cpu = torch.device("cpu")
    loop._warn_if_bfloat16_is_emulated(TrainConfig(matmul="bfloat16"), cpu)
    loop._warn_if_bfloat16_is_emulated(TrainConfig(), cpu)  # float32: never
    warned = [r for r in caplog.records if "emulated" in r.getMessage()]
    assert len(warned) == (0 if native else 1)


def test_each_ddp_rank_draws_its_own_dropout_masks(
    tmp_path: Path, shared_data: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Rank 0 and rank 1 of 2, one after the other in this process: the same global batches,
    # each rank its own half. One seed on both would drop out the same elements of the halves.
    config = _config(shared_data, epochs=1, model=ModelConfig())
    monkeypatch.setattr(torch.nn.parallel, "DistributedDataParallel", lambda net: net)
    monkeypatch.setattr(loop.dist, "barrier", lambda: None)
    dropout_forward = Dropout.forward
    masks: dict[int, list[torch.Tensor]] = {0: [], 1: []}
    for rank in (0, 1):

        def record(self: Dropout, x: torch.Tensor, rank: int = rank) -> torch.Tensor:
            before = torch.get_rng_state()
            out = dropout_forward(self, x)
            if self.training and self.p > 0:  # the same draw again, on ones: the mask itself
                after = torch.get_rng_state()
                torch.set_rng_state(before)
                masks[rank].append(dropout_forward(self, torch.ones_like(x)) != 0)
                torch.set_rng_state(after)
            return out

        monkeypatch.setattr(Dropout, "forward", record)
        monkeypatch.setattr(loop, "_world", lambda rank=rank: (rank, 2))
        train(config, tmp_path / f"rank{rank}")
    assert len(masks[0]) == len(masks[1]) > 0
    same = [bool(torch.equal(a, b)) for a, b in zip(masks[0], masks[1], strict=True)]
    assert not any(same)
    assert 0.75 < float(torch.cat([m.flatten() for m in masks[1]]).float().mean()) < 0.85


@pytest.mark.slow
def test_two_ddp_processes_match_one_process(tmp_path: Path, shared_data: Path) -> None:
    config = _config(shared_data, epochs=1)
    train(config, tmp_path / "one")
    overrides = [f"--set={k}={v}" for k, v in (
        ("data", shared_data), ("pct", "random"), ("epochs", 1), ("batch_size", 4),
        ("window_frames", 12), ("lp_frames", 4), ("shape_draws", 1), ("max_clips", 8),
        ("val_windows", 2), ("val_every", 2), ("checkpoint_every", 1), ("model.dropout", 0.0),
    )]  # fmt: skip
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2",
         "--master_port", "29561", "-m", "star_retarget", "train", "--out",
         str(tmp_path / "two"), *overrides],
        check=True, env=env, capture_output=True, timeout=600,
    )  # fmt: skip
    one = load_model(tmp_path / "one" / "model.safetensors").net.state_dict()
    two = load_model(tmp_path / "two" / "model.safetensors").net.state_dict()
    for key in one:
        # float32 sums of two half-batch gradients vs one differ by rounding only, but Adam
        # turns a rounding-level gradient into a full lr step: the key part of each qkv bias
        # has an exactly zero gradient (softmax ignores a constant on the logits), so after
        # two steps of lr 1e-3 it may differ by up to 4e-3. Measured: 1.3e-4 there, 4e-6 on
        # every weight matrix.
        torch.testing.assert_close(two[key], one[key], rtol=1e-3, atol=2.5e-4, msg=key)


def test_set_reaches_a_loss_weight_and_the_model_file_records_every_weight(
    tmp_path: Path, shared_data: Path
) -> None:
    sets = ["losses.lambda_lp=30", "epochs=1", f"data={shared_data}", "pct=random",
            "batch_size=4", "window_frames=12", "lp_frames=4", "shape_draws=1", "max_clips=4",
            "val_windows=1", "model.hidden_channels=16"]  # fmt: skip
    code = main(["train", "--out", str(tmp_path / "run"), *[a for s in sets for a in ("--set", s)]])
    assert code == 0
    with safe_open(str(tmp_path / "run" / "model.safetensors"), framework="pt") as f:
        card = json.loads(f.metadata()["card"])
    recorded = card["config"]["losses"]
    assert recorded == {**asdict(LossConfig()), "lambda_lp": 30.0}
    assert json.loads((tmp_path / "run" / "config.json").read_text())["losses"] == recorded


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("betas=0.5", "betas: expected a list of 2 values"),
        ("betas=0.5,0.9,0.9", "betas: expected a list of 2 values"),
        ("betas=1.5,0.9", "betas must be in [0, 1)"),
        ("weight_decay=-1", "weight_decay must be >= 0"),
        ("val_windows=0", "val_windows must be in [1, 4096]"),
        (f"seed={2**70}", "seed must be in [0, 2**32)"),
        ("batch_size=100000000", "batch_size must be in [1, 4096]"),
        ("window_frames=100000000", "window_frames must be in [3, 3600]"),
        ("shape_draws=100000000", "shape_draws must be in [1, 64]"),
        ("model.hidden_channels=100000000", "hidden_channels must be an integer in [1, 4096]"),
        ("epochs=10000000000", "epochs must be in [1, 100000]"),
        ("augment_bodies=-1", "augment_bodies must be in [0, 1000]"),
    ],
)
def test_config_values_out_of_range_are_one_line_naming_the_set(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], override: str, message: str
) -> None:
    code = main(["train", "--out", str(tmp_path / "run"), "--set", override])
    err = capsys.readouterr().err.strip()
    assert code == 1 and message in err and f"--set {override}" in err and "\n" not in err
    assert not (tmp_path / "run").exists()


def test_print_config_shows_the_resolved_run_and_trains_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["train", "--config", "v2", "--set", "epochs=3", "--print-config"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["epochs"] == 3 and printed["model"]["shape_encoder"] == "descriptor"
    assert printed["losses"]["lambda_lp"] == 40.0  # the `code` loss preset, expanded
    assert main(["train", "--config", "v2"]) == 1  # a real run needs its folder
    assert "--out is required" in capsys.readouterr().err


def test_a_config_that_is_a_fifo_or_a_device_is_refused_unread(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fifo = tmp_path / "run.yaml"
    os.mkfifo(fifo)
    for path in (fifo, Path("/dev/zero")):
        assert main(["train", "--config", str(path), "--print-config"]) == 1
        err = capsys.readouterr().err.strip()
        assert str(path) in err and "not a regular file" in err and "\n" not in err
    big = tmp_path / "big.yaml"
    big.write_text("epochs: 1\n" + "#" * (1 << 20) + "\n")
    assert main(["train", "--config", str(big), "--print-config"]) == 1
    assert "over 1048576 bytes" in capsys.readouterr().err


def test_train_only_moves_the_named_parameters_and_freezes_the_rest(
    tmp_path: Path, shared_data: Path
) -> None:
    model = ModelConfig(
        dropout=0.0, shape_encoder="descriptor", shape_feature_dim=11, build_gain=True
    )
    config = _config(shared_data, model=model, train_only=("gain",), epochs=1, lr=0.05)
    train(config, tmp_path / "run")
    trained = load_model(tmp_path / "run" / "model.safetensors").net.state_dict()
    torch.manual_seed(config.seed)  # what the run's network was built from
    fresh = dict(StarNet(model).named_parameters())  # the statistics are buffers, set anew
    moved = sorted(k for k, v in fresh.items() if not torch.equal(v, trained[k]))
    assert moved == ["gain.linear.bias", "gain.linear.weight"]
    with pytest.raises(StarError, match="train_only names no parameter"):
        train(replace(config, train_only=("gian",)), tmp_path / "typo")
