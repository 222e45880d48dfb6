import numpy as np
import torch
from scipy.spatial.transform import Rotation

from adamorph import geometry as geo
from adamorph.geometry import torch as tgeo


def test_torch_matches_numpy():
    mats = Rotation.random(200, random_state=5).as_matrix()
    six = geo.matrix_to_rot6d(mats) + np.random.default_rng(0).normal(0, 0.1, (200, 6))
    np.testing.assert_allclose(tgeo.rot6d_to_matrix(torch.from_numpy(six)).numpy(), geo.rot6d_to_matrix(six), atol=1e-12)
    np.testing.assert_allclose(tgeo.matrix_to_rot6d(torch.from_numpy(mats)).numpy(), geo.matrix_to_rot6d(mats))
    vec = np.random.default_rng(1).normal(size=(200, 3))
    vec[:5] *= 1e-6  # near-zero branch
    np.testing.assert_allclose(tgeo.so3_exp(torch.from_numpy(vec)).numpy(), geo.so3_exp(vec), atol=1e-12)
    small = vec / np.maximum(np.linalg.norm(vec, axis=1, keepdims=True), 1.0) * 2.0
    np.testing.assert_allclose(tgeo.so3_log(torch.from_numpy(geo.so3_exp(small))).numpy(), small, atol=1e-6)
    quat_wxyz = geo.matrix_to_quat_wxyz(mats)
    np.testing.assert_allclose(tgeo.quat_wxyz_to_matrix(torch.from_numpy(quat_wxyz)).numpy(), mats, atol=1e-12)
    axis = np.array([0.0, 0.6, 0.8])
    angle = np.linspace(-3, 3, 7)
    np.testing.assert_allclose(tgeo.axis_angle_to_matrix_about(torch.from_numpy(axis), torch.from_numpy(angle)).numpy(),
                               geo.axis_angle_to_matrix(angle[:, None] * axis), atol=1e-12)


def test_trace_loss_is_one_minus_cos_and_differentiable():
    angle = torch.tensor([0.0, 0.5, np.pi / 2], dtype=torch.float64, requires_grad=True)
    rot = tgeo.axis_angle_to_matrix_about(torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64), angle)
    loss = tgeo.geodesic_trace_loss(rot, torch.eye(3, dtype=torch.float64).expand(3, 3, 3))
    np.testing.assert_allclose(loss.detach().numpy(), 1 - np.cos(angle.detach().numpy()), atol=1e-12)
    loss.sum().backward()
    assert torch.isfinite(angle.grad).all()
    zero = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    tgeo.so3_exp(zero).sum().backward()
    assert torch.isfinite(zero.grad).all()
