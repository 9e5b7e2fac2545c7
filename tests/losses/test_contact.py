"""L_sc: the closest vertex pair of each contact event, and the pull that closes the gap."""

from __future__ import annotations

import torch
from torch.testing import assert_close

from star_retarget.losses import contact_events, self_contact_loss


def _surfaces(seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    vertices = torch.randn(6, 40, 3, generator=g, dtype=torch.float64) * 10.0
    return vertices, torch.arange(0, 15), torch.arange(15, 40)


def test_events_are_the_closest_vertex_pair_of_each_frame() -> None:
    vertices, a, b = _surfaces()
    frames = torch.tensor([0, 2, 5])
    events = contact_events(vertices, [(frames, a, b)])
    assert events.frames.tolist() == frames.tolist()
    for k, t in enumerate(frames.tolist()):
        distances = torch.cdist(vertices[t, a], vertices[t, b])  # every pair, (15, 25)
        i, j = divmod(int(distances.argmin()), len(b))
        assert events.vertices[events.vertex_a[k]] == a[i]
        assert events.vertices[events.vertex_b[k]] == b[j]


def test_loss_is_the_mean_gap_beyond_the_goal() -> None:
    vertices, a, b = _surfaces(1)
    frames = torch.tensor([1, 3])
    events = contact_events(vertices, [(frames, a, b), (torch.tensor([4]), a[:3], b[:3])])
    posed = vertices[:, events.vertices]
    gaps = [torch.cdist(vertices[t, sa], vertices[t, sb]).min()
            for t, sa, sb in ((1, a, b), (3, a, b), (4, a[:3], b[:3]))]  # fmt: skip
    goal = float(min(gaps)) + 0.5  # the closest event is within the goal and costs nothing
    expected = sum(torch.relu(g - goal) for g in gaps) / 3
    assert_close(self_contact_loss(posed, events, goal), expected)


def test_the_gradient_pulls_the_two_closest_vertices_together() -> None:
    vertices, a, b = _surfaces(2)
    events = contact_events(vertices, [(torch.tensor([0]), a, b)])
    posed = vertices[:, events.vertices].clone().requires_grad_(True)
    self_contact_loss(posed, events, goal_cm=0.0).backward()
    assert posed.grad is not None
    va, vb = int(events.vertex_a[0]), int(events.vertex_b[0])
    towards_b = (posed[0, vb] - posed[0, va]).detach()
    # A step against the gradient moves a towards b and b towards a, and nothing else.
    assert float(-posed.grad[0, va] @ towards_b) > 0 and float(posed.grad[0, vb] @ towards_b) > 0
    assert posed.shape[1] == 2 and posed.grad[1:].abs().max() == 0  # one pair, one frame


def test_no_contact_is_no_loss() -> None:
    vertices, a, b = _surfaces()
    events = contact_events(vertices, [(torch.zeros(0, dtype=torch.int64), a, b)])
    assert events.frames.numel() == 0
    assert self_contact_loss(vertices[:, events.vertices], events, 1.0) == 0
