"""The on-disk shape-code cache: keys, files, and ``star``'s use of it across instances."""

from __future__ import annotations

import dataclasses
import logging
import multiprocessing
from pathlib import Path

import numpy as np
import pytest
import torch

import star_retarget.model.pct as pct_module
import star_retarget.retarget.star as star_method
from star_retarget.core import Character
from star_retarget.data.build import BUILD_FEATURES
from star_retarget.model import save_model
from star_retarget.model.config import ModelConfig
from star_retarget.model.star import StarNet
from star_retarget.retarget.shape_cache import (
    ShapeCodeCache,
    cache_folder,
    file_digest,
    mesh_digest,
)

CPU = torch.device("cpu")


@pytest.fixture(scope="module")
def descriptor_model(tmp_path_factory) -> Path:
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("model") / "descriptor.safetensors"
    config = ModelConfig(shape_encoder="descriptor", shape_feature_dim=len(BUILD_FEATURES))
    save_model(path, StarNet(config).eval(), None, {}, {})
    return path


class _FakePCT:
    """Stands in for ``encode_shape``: a seeded (B, 1024) code per call of B point sets, counted."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, pct, points) -> torch.Tensor:
        self.calls += 1
        generator = torch.Generator().manual_seed(self.calls)
        return torch.randn(points.shape[0], 1024, generator=generator)


def _never(*args, **kwargs):
    raise AssertionError("the encoder ran although the code was cached")


def _cache_files(environment_folder: Path) -> list[Path]:
    return sorted(environment_folder.rglob("*.code"))


def test_a_second_network_reads_the_pct_code_from_disk(
    model_file: Path, slim: Character, monkeypatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("STAR_CACHE_DIR", str(tmp_path))
    fake = _FakePCT()
    monkeypatch.setattr(pct_module, "encode_shape", fake)
    first = star_method._Network(model_file, CPU).shape_code(slim)
    assert fake.calls == 1
    assert len(_cache_files(tmp_path)) == 1
    # Another instance (as a new process would be) has no codes in memory.
    monkeypatch.setattr(pct_module, "encode_shape", _never)
    again = star_method._Network(model_file, CPU).shape_code(slim)
    assert torch.equal(again, first)  # float32 stored bit for bit


def test_a_second_network_reads_the_descriptor_from_disk(
    descriptor_model: Path, stout: Character, monkeypatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("STAR_CACHE_DIR", str(tmp_path))
    first = star_method._Network(descriptor_model, CPU).shape_code(stout)
    assert first.shape == (len(BUILD_FEATURES),)
    monkeypatch.setattr(star_method, "build_descriptor", _never)
    again = star_method._Network(descriptor_model, CPU).shape_code(stout)
    assert torch.equal(again, first)


def test_the_same_character_is_read_once_per_network(
    model_file: Path, slim: Character, monkeypatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("STAR_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(pct_module, "encode_shape", _FakePCT())
    star_method._Network(model_file, CPU).shape_code(slim)
    network = star_method._Network(model_file, CPU)
    network.shape_code(slim)
    for path in _cache_files(tmp_path):
        path.unlink()  # a second look-up must come from memory, not from disk
    monkeypatch.setattr(pct_module, "encode_shape", _never)
    network.shape_code(slim)


@pytest.mark.parametrize(
    "damage",
    [
        lambda data: data[: len(data) // 2],  # truncated by a crash of a non-atomic writer
        lambda data: data[:-4] + bytes(4),  # the last value changed
        lambda data: b"",
        lambda data: b"not a cache file",
    ],
    ids=["truncated", "flipped", "empty", "garbage"],
)
def test_a_corrupt_file_is_recomputed_and_rewritten(
    damage, model_file: Path, slim: Character, monkeypatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("STAR_CACHE_DIR", str(tmp_path))
    fake = _FakePCT()
    monkeypatch.setattr(pct_module, "encode_shape", fake)
    first = star_method._Network(model_file, CPU).shape_code(slim)
    (path,) = _cache_files(tmp_path)
    whole = path.read_bytes()
    path.write_bytes(damage(whole))
    again = star_method._Network(model_file, CPU).shape_code(slim)
    assert fake.calls == 2  # encoded again, no error
    assert not torch.equal(again, first)  # the fake's second code, not the damaged file's
    assert len(path.read_bytes()) == len(whole)
    assert torch.equal(ShapeCodeCache(path.parent).load(path.stem, 1024), again)  # rewritten


def test_no_cache_encodes_every_time_and_writes_nothing(
    model_file: Path, slim: Character, monkeypatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("STAR_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("STAR_NO_CACHE", "1")
    fake = _FakePCT()
    monkeypatch.setattr(pct_module, "encode_shape", fake)
    star_method._Network(model_file, CPU).shape_code(slim)
    star_method._Network(model_file, CPU).shape_code(slim)
    assert fake.calls == 2
    assert not any(tmp_path.iterdir())


def test_an_unwritable_cache_is_skipped_with_a_warning(
    model_file: Path, slim: Character, monkeypatch, tmp_path: Path, caplog
) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    monkeypatch.setenv("STAR_CACHE_DIR", str(blocker))  # its shape_codes/ cannot be made
    monkeypatch.setattr(pct_module, "encode_shape", _FakePCT())
    with caplog.at_level(logging.WARNING, logger="star_retarget.retarget.shape_cache"):
        code = star_method._Network(model_file, CPU).shape_code(slim)
    assert code.shape == (1024,)
    assert "STAR_NO_CACHE=1" in caplog.text


def test_keys_follow_the_mesh_the_model_and_the_kind(slim: Character, stout: Character) -> None:
    renamed = dataclasses.replace(slim, name="another name")  # same mesh data, new object
    assert mesh_digest(renamed) == mesh_digest(slim)
    assert mesh_digest(stout) != mesh_digest(slim)
    moved = slim.rest_vertices_cm.copy()
    moved[0, 0] += 1e-3
    assert mesh_digest(dataclasses.replace(slim, rest_vertices_cm=moved)) != mesh_digest(slim)
    weights = slim.skinning_weights[:, ::-1].copy()
    assert mesh_digest(dataclasses.replace(slim, skinning_weights=weights)) != mesh_digest(slim)
    key = ShapeCodeCache.key("m", mesh_digest(slim), "pct:42")
    assert ShapeCodeCache.key("m", mesh_digest(stout), "pct:42") != key
    assert ShapeCodeCache.key("n", mesh_digest(slim), "pct:42") != key
    assert ShapeCodeCache.key("m", mesh_digest(slim), "descriptor") != key


def test_the_model_digest_is_of_the_file(model_file: Path, descriptor_model: Path) -> None:
    assert file_digest(model_file) == file_digest(Path(str(model_file)))
    assert file_digest(model_file) != file_digest(descriptor_model)


def test_the_cache_folder_follows_the_environment(tmp_path: Path) -> None:
    home = Path.home()
    assert cache_folder({}) == home / ".cache" / "star-retarget" / "shape_codes"
    xdg = {"XDG_CACHE_HOME": str(tmp_path / "xdg")}
    assert cache_folder(xdg) == tmp_path / "xdg" / "star-retarget" / "shape_codes"
    # A relative XDG_CACHE_HOME is invalid under the XDG spec: ignored.
    assert cache_folder({"XDG_CACHE_HOME": "rel"}) == cache_folder({})
    override = {**xdg, "STAR_CACHE_DIR": str(tmp_path / "mine")}
    assert cache_folder(override) == tmp_path / "mine" / "shape_codes"
    assert cache_folder({**override, "STAR_NO_CACHE": "1"}) is None
    assert cache_folder({**override, "STAR_NO_CACHE": "0"}) == tmp_path / "mine" / "shape_codes"


def _write_many(folder: str, key: str, seed: int, times: int) -> None:
    cache = ShapeCodeCache(Path(folder))
    code = torch.full((1024,), float(seed))
    for _ in range(times):
        cache.store(key, code)


def test_two_writers_leave_one_whole_file(tmp_path: Path) -> None:
    # Two processes write different codes under one key while this one reads. Once a file is
    # there, every read must find a whole code of one writer: a writer that truncated the
    # file in place would show a reader a short file (a miss) some of the time.
    cache, key = ShapeCodeCache(tmp_path), "k" * 64
    context = multiprocessing.get_context("fork")  # no re-import of torch in the children
    writers = [
        context.Process(target=_write_many, args=(str(tmp_path), key, seed, 300)) for seed in (1, 2)
    ]
    for writer in writers:
        writer.start()
    reads, misses_after_first = 0, 0
    while any(writer.is_alive() for writer in writers):
        code = cache.load(key, 1024)
        if code is None:
            misses_after_first += reads > 0
            continue
        reads += 1
        values = np.unique(code.numpy())
        assert len(values) == 1 and values[0] in (1.0, 2.0), values
    for writer in writers:
        writer.join()
        assert writer.exitcode == 0
    assert misses_after_first == 0
    final = cache.load(key, 1024)
    assert final is not None and float(final[0]) in (1.0, 2.0)
    assert [p.name for p in tmp_path.iterdir()] == [f"{key}.code"]  # no temporary left
