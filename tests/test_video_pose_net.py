"""cream.video.pose_net: the documented output (axis-angle, translation, and the 4x4 T_target_to_source
that maps target-camera points into the source camera), near the identity at initialisation, cheap, with
gradients; its own module, outside any student."""

from __future__ import annotations

import torch

from cream.video.geometry import pose_vec_to_matrix
from cream.video.pose_net import PoseNet


def frames(b: int = 2, h: int = 48, w: int = 64) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return torch.rand(b, 3, h, w, generator=g), torch.rand(b, 3, h, w, generator=g)


def test_the_output_has_the_documented_shapes_and_convention():
    torch.manual_seed(0)
    net = PoseNet()
    target, source = frames()
    out = net(target, source)
    assert set(out) == {"axis_angle", "translation", "T_target_to_source"}
    assert out["axis_angle"].shape == (2, 3) and out["translation"].shape == (2, 3)
    T = out["T_target_to_source"]
    assert T.shape == (2, 4, 4)
    assert torch.allclose(T, pose_vec_to_matrix(out["axis_angle"], out["translation"]))
    R = T[:, :3, :3]
    assert torch.allclose(R @ R.transpose(1, 2), torch.eye(3).expand(2, 3, 3), atol=1e-5)
    assert torch.allclose(torch.linalg.det(R), torch.ones(2), atol=1e-5)
    assert torch.equal(T[:, 3], torch.tensor([[0.0, 0, 0, 1]] * 2))
    # X_s = R X_t + t: the target camera's centre sits at t in the source camera
    assert torch.allclose((T @ torch.tensor([0.0, 0, 0, 1]))[:, :3], out["translation"])


def test_it_starts_near_the_identity_and_sees_the_order_of_the_pair():
    torch.manual_seed(0)
    net = PoseNet()
    target, source = frames()
    with torch.no_grad():
        out, swapped = net(target, source), net(source, target)
    assert float((out["T_target_to_source"] - torch.eye(4)).abs().max()) < 0.02  # outputs scaled by 0.01
    assert not torch.allclose(swapped["axis_angle"], out["axis_angle"])


def test_it_is_small_and_has_gradients():
    net = PoseNet()
    assert sum(p.numel() for p in net.parameters()) < 500_000
    target, source = frames(1)
    net(target, source)["T_target_to_source"].sum().backward()
    grads = [p.grad for p in net.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert grads[0].abs().sum() > 0


def test_it_is_its_own_module():
    net = PoseNet()
    assert {k.split(".")[0] for k in net.state_dict()} == {"encoder", "head"}
    assert not any(type(m).__module__.startswith("cream.models") for m in net.modules())
