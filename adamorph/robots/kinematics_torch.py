"""Differentiable batched forward kinematics in torch (any leading batch shape, float32/64).

Same tree walk as the NumPy version; results are built with ``torch.stack`` rather than in-place
writes so autograd sees a clean graph.
"""

from __future__ import annotations

import torch

from adamorph.geometry import torch as tgeo
from adamorph.robots.tree import HINGE, KinematicTree


class TorchFK(torch.nn.Module):
    """FK module holding the tree constants as buffers (so ``.to(device, dtype)`` works)."""

    def __init__(self, tree: KinematicTree, dtype: torch.dtype = torch.float64) -> None:
        super().__init__()
        self.tree = tree
        f = lambda a: torch.as_tensor(a, dtype=dtype)  # noqa: E731
        self.register_buffer("body_pos", f(tree.body_pos))
        self.register_buffer("body_rot", tgeo.quat_wxyz_to_matrix(f(tree.body_quat)))
        self.register_buffer("joint_axis", f(tree.joint_axis))
        self.register_buffer("joint_anchor", f(tree.joint_anchor))
        self.register_buffer("joint_ref", f(tree.joint_ref))
        axis = f(tree.joint_axis)
        zero = torch.zeros_like(axis[:, 0])
        skew = torch.stack(
            [
                torch.stack([zero, -axis[:, 2], axis[:, 1]], -1),
                torch.stack([axis[:, 2], zero, -axis[:, 0]], -1),
                torch.stack([-axis[:, 1], axis[:, 0], zero], -1),
            ],
            -2,
        )
        self.register_buffer("joint_skew", skew)

    def forward(
        self,
        root_pos: torch.Tensor,
        root_quat_wxyz: torch.Tensor,
        dof_pos: torch.Tensor,
        body_ids: list[int] | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """root_pos (...,3), root_quat_wxyz (...,4), dof_pos (...,N) -> pos (...,B,3), rot (...,B,3,3)."""
        tree = self.tree
        q = dof_pos - self.joint_ref
        eye = torch.eye(3, dtype=root_pos.dtype, device=root_pos.device)
        pos: list[torch.Tensor | None] = [None] * tree.nbody
        rot: list[torch.Tensor | None] = [None] * tree.nbody
        pos[0] = torch.zeros_like(root_pos)
        rot[0] = eye.expand(*root_pos.shape[:-1], 3, 3)
        for b in range(1, tree.nbody):
            if b == tree.root_body:
                pos[b], rot[b] = root_pos, tgeo.quat_wxyz_to_matrix(root_quat_wxyz)
                continue
            p = int(tree.parent[b])
            xpos = pos[p] + (rot[p] @ self.body_pos[b].unsqueeze(-1)).squeeze(-1)
            xrot = rot[p] @ self.body_rot[b]
            for k in tree.body_joints[b]:
                angle = q[..., k, None, None]
                if tree.joint_type[k] == HINGE:
                    anchor = self.joint_anchor[k]
                    anchor_w = xpos + (xrot @ anchor.unsqueeze(-1)).squeeze(-1)
                    kk = self.joint_skew[k]
                    local = eye + torch.sin(angle) * kk + (1 - torch.cos(angle)) * (kk @ kk)
                    xrot = xrot @ local
                    xpos = anchor_w - (xrot @ anchor.unsqueeze(-1)).squeeze(-1)
                else:
                    xpos = xpos + (xrot @ self.joint_axis[k].unsqueeze(-1)).squeeze(-1) * q[..., k, None]
            pos[b], rot[b] = xpos, xrot
        ids = range(tree.nbody) if body_ids is None else body_ids
        return torch.stack([pos[i] for i in ids], -2), torch.stack([rot[i] for i in ids], -3)
