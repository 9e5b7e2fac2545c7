"""The bind-pose conversion shared by the glTF and FBX readers, on a small analytic rig."""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from star_retarget.geometry import forward_kinematics
from star_retarget.rig.bind import bind_skeleton, rig_motion, rotation_part, trs_matrices


def _affine(rotation: Rotation, translation, scale: float = 1.0) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation.as_matrix() * scale
    m[:3, 3] = translation
    return m


def test_bind_pose_is_identity_and_fk_reproduces_world_positions() -> None:
    rng = np.random.default_rng(0)
    # A 3-joint chain under an armature scaled by 0.01 (cm inside, m outside), with
    # arbitrary bind rotations on every joint, as Mixamo glTF files have.
    armature = _affine(Rotation.from_euler("x", -90, degrees=True), [0.0, 0.0, 0.0], 0.01)
    bind_local = [
        _affine(Rotation.random(random_state=1), [1.0, 100.0, 2.0]),
        _affine(Rotation.random(random_state=2), [0.0, 20.0, 0.0]),
        _affine(Rotation.random(random_state=3), [0.0, 0.0, 30.0]),
    ]
    parents = [-1, 0, 1]

    def world(local: list[np.ndarray]) -> np.ndarray:
        out = []
        for j, p in enumerate(parents):
            out.append((armature if p < 0 else out[p]) @ local[j])
        return np.stack(out)

    bind = world(bind_local)
    skeleton, bind_rotations = bind_skeleton(["a:Hips", "a:Spine", "a:Neck"], parents, bind, 100.0)
    assert skeleton.joint_names == ("Hips", "Spine", "Neck")
    np.testing.assert_allclose(skeleton.rest_positions_cm, bind[:, :3, 3] * 100.0, atol=1e-12)
    # Frame 0: the bind pose; frame 1: every joint turned by a random rotation, bones rigid.
    posed_local = [
        m @ _affine(Rotation.from_rotvec(rng.normal(size=3)), [0.0, 0.0, 0.0]) for m in bind_local
    ]
    posed_local[0][:3, 3] += [5.0, -3.0, 7.0]  # the root also moves
    frames = np.stack([bind, world(posed_local)])  # (2, 3, 4, 4)
    motion = rig_motion(skeleton, bind_rotations, frames, 100.0, 30.0, "test")
    np.testing.assert_allclose(np.abs(motion.rotations[0, :, 0]), 1.0, atol=1e-12)
    _, positions = forward_kinematics(
        torch.tensor(motion.rotations),
        torch.tensor(skeleton.offsets_cm),
        skeleton.parents,
        torch.tensor(motion.root_positions_cm),
    )
    # float64 throughout: exact to rounding.
    np.testing.assert_allclose(positions.numpy(), frames[..., :3, 3] * 100.0, atol=1e-9)


def test_rotation_part_and_trs() -> None:
    r = Rotation.random(4, random_state=0)
    xyzw = r.as_quat()  # scipy's layout is (x, y, z, w), as glTF's
    m = trs_matrices(np.zeros((4, 3)), xyzw, np.full((4, 3), 0.01))
    np.testing.assert_allclose(m[:, :3, :3], r.as_matrix() * 0.01, atol=1e-15)
    np.testing.assert_allclose(rotation_part(m[:, :3, :3]), r.as_matrix(), atol=1e-12)
