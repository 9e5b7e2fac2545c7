"""``star`` must depend on the target's build (benchmarks/shape_sensitivity.py).

The first test holds the packaged model to issue 32's line on real characters (residuals onto
the slimmest and the broadest differ by at least 25 % of their mean, the slim one smaller);
star_v1, still loadable, fails it: its PCT code is nearly the same for every character (the
two residuals agree to about 1e-5 of their size). The others check, with random weights,
that the descriptor path carries the target's code through to Q_B at all.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from star_retarget.core import LIMB_JOINTS, Character
from star_retarget.data.build import BUILD_FEATURES, build_descriptor
from star_retarget.data.humanoid import SLIM, STOUT, make_humanoid
from star_retarget.data.procedural import walk_and_clap
from star_retarget.geometry import quat_angle, quat_conjugate, quat_mul, quat_normalize
from star_retarget.model import save_model
from star_retarget.model.config import ModelConfig
from star_retarget.model.star import StarNet
from star_retarget.retarget import build_method, retarget
from tests._benchmarks import benchmark_module

OTHER_JOINTS = [j for j in range(22) if j not in LIMB_JOINTS]
DESCRIPTOR = ModelConfig(shape_encoder="descriptor", shape_feature_dim=len(BUILD_FEATURES))


@pytest.fixture(scope="module")
def sensitivity():
    with benchmark_module("shape_sensitivity") as module:
        yield module


@pytest.fixture(scope="module")
def bodies() -> tuple[Character, Character]:
    return make_humanoid(SLIM), make_humanoid(STOUT)


def _descriptor_net(bodies: tuple[Character, Character]) -> StarNet:
    """A random descriptor StarNet whose statistics put the two bodies about 1 std apart.

    With the default statistics (mean 0, std 1) the raw descriptors (about 0.03 apart) would
    reach the network as a tiny signal; the trained model standardises them the same way.
    """
    torch.manual_seed(0)
    net = StarNet(DESCRIPTOR).eval()  # eval: no dropout, so one input gives one output
    a, b = (torch.from_numpy(build_descriptor(c)) for c in bodies)
    net.set_shape_stats(0.5 * (a + b), 0.5 * (a - b).abs() + 1e-3)
    return net


@pytest.mark.parametrize(
    "checkpoint",
    [
        None,
        pytest.param(
            "star_v1.safetensors",
            marks=pytest.mark.xfail(
                strict=True, reason="star_v1 applies one fixed correction to every target"
            ),
        ),
    ],
)
def test_the_packaged_model_depends_on_the_targets_build(
    sensitivity, shared_data: Path, checkpoint: str | None
) -> None:
    result = sensitivity.measure(data=shared_data / "mixamo", checkpoint=checkpoint)
    summary = (
        f"{result.slim} (build {result.slim_index:.3f}): {result.slim_deg:.4f} deg, "
        f"{result.broad} (build {result.broad_index:.3f}): {result.broad_deg:.4f} deg, "
        f"relative difference {100 * result.relative_difference:.2f} %"
    )
    assert result.slim_index < result.broad_index
    assert result.relative_difference >= 0.25, summary
    assert result.slim_deg < result.broad_deg, summary


def test_the_limb_residual_is_the_angle_between_results(sensitivity) -> None:
    motion = walk_and_clap(make_humanoid(SLIM).skeleton, 20.0, walk_s=0.5, clap_s=0.25)
    turned = motion.rotations.copy()
    half = np.deg2rad(10.0) / 2  # 10 degrees about x on every limb joint, nothing elsewhere
    turn = torch.tensor([np.cos(half), np.sin(half), 0.0, 0.0])
    limbs = list(LIMB_JOINTS)
    turned[:, limbs] = quat_mul(torch.tensor(turned[:, limbs]), turn).numpy()
    other = type(motion)(motion.skeleton, turned, motion.root_positions_cm, motion.fps)
    assert sensitivity.limb_residual_deg(other, motion) == pytest.approx(10.0, abs=1e-4)
    assert sensitivity.limb_residual_deg(motion, motion) == pytest.approx(0.0, abs=1e-4)


def test_a_descriptor_network_changes_with_the_target_code(bodies) -> None:
    net = _descriptor_net(bodies)
    generator = torch.Generator().manual_seed(1)
    q_a = quat_normalize(torch.randn(1, 30, 22, 4, generator=generator))  # (B, T, J, 4)
    slim, stout = (torch.from_numpy(build_descriptor(c))[None] for c in bodies)
    with torch.no_grad():
        onto_slim = net(q_a, slim, slim)
        onto_stout = net(q_a, slim, stout)
        again = net(q_a, slim, slim)
    assert torch.equal(again, onto_slim)
    # Decision 3 (a): the code only moves the limb joints.
    assert torch.equal(onto_stout[..., OTHER_JOINTS, :], onto_slim[..., OTHER_JOINTS, :])
    between = quat_angle(quat_mul(quat_conjugate(onto_slim), onto_stout))[..., list(LIMB_JOINTS)]
    # Float32 noise is ~1e-6 rad; measured a mean of 0.16 rad (0.01-0.33) with these weights.
    assert float(between.mean()) > 1e-2


def test_star_with_a_descriptor_model_follows_the_target_alone(
    bodies, tmp_path: Path, sensitivity
) -> None:
    path = tmp_path / "descriptor.safetensors"
    save_model(path, _descriptor_net(bodies), None, {}, {})
    slim, stout = bodies
    method = build_method("star", path)
    motion = walk_and_clap(slim.skeleton, 20.0, walk_s=1.0, clap_s=0.25)
    residuals = [
        sensitivity.limb_residual_deg(
            retarget(motion, slim, target, method), retarget(motion, slim, target, "copy")
        )
        for target in (slim, stout, slim)
    ]
    assert residuals[0] == residuals[2]  # the same target gives the same Q_B
    assert abs(residuals[1] - residuals[0]) > 1.0  # degrees; measured 21.96 and 19.77
