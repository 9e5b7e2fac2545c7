"""LossConfig presets and YAML validation (Decision 7, STYLE §7)."""

from __future__ import annotations

from pathlib import Path

import pytest

from star_retarget.config import config_from_dict
from star_retarget.errors import StarInputError
from star_retarget.losses import LossConfig, load_loss_config, loss_preset


def test_code_preset_is_the_dataclass_default() -> None:
    assert loss_preset("code") == LossConfig()
    code = loss_preset("code")
    assert (code.lambda_con, code.lambda_lp, code.lambda_twist, code.num_limb_vertices) == (
        0.01,
        40.0,  # Decision 4: 4 × the code's 10.0
        10.0,
        300,
    )


def test_paper_preset() -> None:
    paper = loss_preset("paper")
    assert (paper.lambda_rec, paper.lambda_con, paper.lambda_lp) == (0.1, 0.1, 5.0)
    assert paper.lambda_twist == 0.0 and paper.num_limb_vertices == 400
    assert paper.num_reference_vertices == 4000


def test_unknown_key_is_rejected_with_a_suggestion(tmp_path: Path) -> None:
    path = tmp_path / "losses.yaml"
    path.write_text("lambda_lpp: 3.0\n")
    with pytest.raises(
        StarInputError, match=r"losses\.yaml: unknown key 'lambda_lpp'; did you mean 'lambda_lp'\?"
    ):
        load_loss_config(path)


def test_values_are_converted_or_rejected_by_type(tmp_path: Path) -> None:
    path = tmp_path / "losses.yaml"
    path.write_text("lambda_lp: 3\nnum_limb_vertices: 50\nsdf_with_limb: true\n")
    config = load_loss_config(path)
    assert config.lambda_lp == 3.0 and isinstance(config.lambda_lp, float)
    assert config.num_limb_vertices == 50 and config.sdf_with_limb is True
    with pytest.raises(StarInputError, match=r"x\.yaml: num_limb_vertices: expected an integer"):
        config_from_dict(LossConfig, {"num_limb_vertices": 50.5}, "x.yaml")
    with pytest.raises(StarInputError, match="sdf_with_limb: expected true or false"):
        config_from_dict(LossConfig, {"sdf_with_limb": 1}, "x.yaml")
    with pytest.raises(StarInputError, match="lambda_tc: expected a finite number, got 'nan'"):
        config_from_dict(LossConfig, {"lambda_tc": "nan"}, "x.yaml")
    # Command-line strings are converted to the field's type.
    assert config_from_dict(LossConfig, {"lambda_tc": "2"}, "--option").lambda_tc == 2.0


def test_invalid_values_and_presets() -> None:
    with pytest.raises(ValueError, match="lambda_j must be a finite number >= 0"):
        LossConfig(lambda_j=-1.0)
    with pytest.raises(ValueError, match="num_limb_vertices"):
        LossConfig(num_limb_vertices=0)
    with pytest.raises(StarInputError, match="unknown losses preset 'papr'; did you mean 'paper'"):
        loss_preset("papr")
