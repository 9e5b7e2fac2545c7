"""Self-contact loss L_sc: bring together the body parts that touch on the source (issue 36).

Penetration losses push surfaces apart, so on their own they let a clap open up or a hand on
the hip float. L_sc is their counterpart: for every event, a (frame, pair of parts) where the
source's two surfaces touch (``metrics.self_contacts``), the target's closest two vertices of
the pair's surfaces a, b are pulled together until they are within ``goal_cm``:

    L_sc = Σ_events ReLU(‖x_a − x_b‖ − goal) / #events    (cm)

The closest vertices are searched exactly by ``contact_events`` (no gradient) and kept for a
few steps, as ``nearest_references`` keeps L_lp's references: between searches a step poses
two vertices per event instead of whole surfaces. L_lp keeps the surfaces from passing
through each other.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import torch
from torch import Tensor

from ..geometry.nearest import nearest_neighbor

__all__ = ["ContactEvents", "contact_events", "self_contact_loss"]


class ContactEvents(NamedTuple):
    """The source's contact events of a window and the target's closest vertices of each.

    Attributes:
        frames: (E,) int64 frame of each event.
        vertex_a, vertex_b: (E,) int64 the closest vertex of each of the pair's two surfaces,
            indices into ``vertices``.
        vertices: (U,) int64 the distinct vertices of ``vertex_a`` and ``vertex_b``, in the
            index space of the posed set they were searched on; vertex_a and vertex_b index
            this list, so a step poses only these.
    """

    frames: Tensor
    vertex_a: Tensor
    vertex_b: Tensor
    vertices: Tensor


@torch.no_grad()
def contact_events(
    vertices: Tensor, touching: Sequence[tuple[Tensor, Tensor, Tensor]]
) -> ContactEvents:
    """The closest vertex pair of each source contact on the posed target.

    Args:
        vertices: (T, V, 3) posed vertices of the target's contact surfaces, cm.
        touching: per pair, (frames (F,) int64 where the source touches, surface a (Na,),
            surface b (Nb,) int64 vertex indices into V).
    Returns:
        the events, their vertices renumbered into ``ContactEvents.vertices``.
    """
    frames, first, second = [], [], []
    for pair_frames, surface_a, surface_b in touching:
        if pair_frames.numel() == 0:
            continue
        posed = vertices.index_select(0, pair_frames)
        a, b = posed.index_select(1, surface_a), posed.index_select(1, surface_b)
        nearest_b, sq_dist = nearest_neighbor(a, b)  # (F, Na): brute force, both are thinned
        closest_a = sq_dist.min(dim=-1).indices  # (F,)
        frames.append(pair_frames)
        first.append(surface_a[closest_a])
        second.append(surface_b[nearest_b.gather(1, closest_a[:, None])[:, 0]])
    if not frames:
        empty = torch.zeros(0, dtype=torch.int64)
        return ContactEvents(empty, empty, empty, empty)
    used, inverse = torch.unique(torch.cat(first + second), return_inverse=True)
    count = sum(f.numel() for f in frames)
    return ContactEvents(torch.cat(frames), inverse[:count], inverse[count:], used)


def self_contact_loss(vertices: Tensor, events: ContactEvents, goal_cm: float) -> Tensor:
    """L_sc: mean over the events of how far the closest vertices are beyond ``goal_cm``.

    Args:
        vertices: (T, U, 3) the posed ``events.vertices``, cm, with their gradient.
        events: from ``contact_events``.
        goal_cm: the distance under which an event costs nothing, cm (below the metric's
            contact threshold, so a satisfied event also counts as kept).
    Returns:
        () L_sc in cm; 0 without events.
    """
    if events.frames.numel() == 0:
        return vertices.new_zeros(())
    gap = vertices[events.frames, events.vertex_a] - vertices[events.frames, events.vertex_b]
    distance = (gap * gap).sum(-1).clamp_min(1e-12).sqrt()
    return torch.relu(distance - goal_cm).mean()
