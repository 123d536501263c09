"""Tests of tric.methods.dpl.policy: the DPL baselines of Sec. 2.1 (Eq. (1), Eq. (2)) and Sec. 4.2."""

import io

import numpy as np
import pytest
import torch

from tric.methods.dpl.policy import (
    Policy,
    fit_metrics,
    loss_howard,
    loss_mse,
    policy_step,
    train_policy,
)

F64 = torch.float64

# Three steps in 2-D; the third demonstrated step is zero.
PRED = torch.tensor([[1.0, 2.0], [0.0, 1.0], [7.0, 7.0]], dtype=F64)
U = torch.tensor([[1.0, 0.0], [3.0, 4.0], [0.0, 0.0]], dtype=F64)


def test_loss_mse_hand_computed():
    # ||(0, 2)||^2 = 4, ||(-3, -3)||^2 = 18, ||(7, 7)||^2 = 98; mean = 120 / 3 = 40.
    assert loss_mse(PRED, U).item() == pytest.approx(40.0, abs=1e-12)
    # Two steps only: (4 + 18) / 2 = 11.
    assert loss_mse(PRED[:2], U[:2]).item() == pytest.approx(11.0, abs=1e-12)


def test_loss_howard_hand_computed():
    # Step 1: ||u|| = 1, pi.u/||u|| = 1 -> 0.
    # Step 2: ||u|| = 5, pi.u/||u|| = 4/5 = 0.8 -> (5 - 0.8)^2 = 17.64.
    # Step 3: u = 0 -> 0 by the guard, still counted in the mean: 17.64 / 3 = 5.88.
    assert loss_howard(PRED, U).item() == pytest.approx(5.88, abs=1e-12)
    assert loss_howard(PRED[:2], U[:2]).item() == pytest.approx(8.82, abs=1e-12)


def test_howard_null_space_and_scaling():
    """Eq. (2) is 0 for pi = u and for pi = u + v with v orthogonal to u (it cannot see v)."""
    g = torch.Generator().manual_seed(3)
    u = torch.randn(50, 14, generator=g, dtype=F64)
    w = torch.randn(50, 14, generator=g, dtype=F64)
    v = w - (w * u).sum(-1, keepdim=True) / u.pow(2).sum(-1, keepdim=True) * u
    assert (v * u).sum(-1).abs().max().item() < 1e-12
    assert v.norm(dim=-1).min().item() > 0.1
    assert loss_howard(u, u).item() == pytest.approx(0.0, abs=1e-24)
    assert loss_howard(u + v, u).item() == pytest.approx(0.0, abs=1e-24)
    # Eq. (1) does see v: mean ||v||^2.
    expected = v.pow(2).sum(-1).mean().item()
    assert loss_mse(u + v, u).item() == pytest.approx(expected, rel=1e-12)
    # Along u: pi = (1 + a) u gives (a ||u||)^2 per step, whatever v is added.
    a = 0.3
    expected = (a**2 * u.pow(2).sum(-1)).mean().item()
    assert loss_howard((1 + a) * u + v, u).item() == pytest.approx(expected, rel=1e-12)


def test_loss_gradients():
    g = torch.Generator().manual_seed(4)
    u = torch.randn(6, 5, generator=g, dtype=F64)
    u[2] = 0.0  # a zero step: the guard must keep gradients finite (and zero for that row)
    pred = torch.randn(6, 5, generator=g, dtype=F64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda p: loss_howard(p, u), (pred,))
    assert torch.autograd.gradcheck(lambda p: loss_mse(p, u), (pred,))
    (grad,) = torch.autograd.grad(loss_howard(pred, u), pred)
    assert torch.isfinite(grad).all()
    assert grad[2].abs().max().item() == 0.0


def test_losses_reject_shape_mismatch():
    with pytest.raises(ValueError):
        loss_mse(PRED, U[:2])
    with pytest.raises(ValueError):
        loss_howard(PRED[0], U[0])


def test_fit_metrics_hand_computed():
    m = fit_metrics(PRED, U)
    # mean(u) = (4/3, 4/3); sum ||u - mean||^2 = 26/9 + 80/9 + 32/9 = 138/9; residual 120.
    assert m["r2"] == pytest.approx(1.0 - 120.0 / (138.0 / 9.0), rel=1e-12)
    # cos over the two nonzero steps: 1/sqrt(5) and 4/5.
    assert m["cosine"] == pytest.approx(0.5 * (1.0 / np.sqrt(5.0) + 0.8), rel=1e-12)
    assert m["loss_mse"] == pytest.approx(40.0)
    assert m["loss_howard"] == pytest.approx(5.88)


def _linear_field(seed, n, A, c):
    g = torch.Generator().manual_seed(seed)
    y = 2.0 * torch.randn(n, A.shape[1], generator=g, dtype=F64) + 1.0
    return y, y @ A.T + c


def _field():
    g = torch.Generator().manual_seed(0)
    A = 0.01 * torch.randn(14, 20, generator=g, dtype=F64)
    c = 0.005 * torch.randn(14, generator=g, dtype=F64)
    return A, c


def test_fits_linear_field_and_generalises():
    A, c = _field()
    y, u = _linear_field(1, 500, A, c)
    policy, hist = train_policy(y, u, "mse", seed=0)
    assert hist["r2"] > 0.99
    assert hist["cosine"] > 0.99
    assert hist["train_loss"][-1] < 0.02 * hist["train_loss"][0]
    y_test, u_test = _linear_field(2, 500, A, c)
    m = fit_metrics(policy_step(policy, y_test), u_test)
    assert m["r2"] > 0.95
    assert min(m["r2_per_joint"]) > 0.9


def test_howard_training_fits_projection_only():
    """Training on Eq. (2) drives Eq. (2) down; the history reports the fit honestly."""
    A, c = _field()
    y, u = _linear_field(1, 500, A, c)
    policy, hist = train_policy(y, u, "howard", seed=0, iterations=300)
    assert hist["train_loss"][-1] < 0.05 * hist["train_loss"][0]
    with torch.no_grad():
        pred = policy(y)
    assert hist["final_loss"] == pytest.approx(loss_howard(pred, u).item(), rel=1e-10)
    assert hist["loss_mse"] == pytest.approx(loss_mse(pred, u).item(), rel=1e-10)
    assert hist["r2"] == pytest.approx(fit_metrics(pred, u)["r2"], rel=1e-10)


def test_adam_path_fits():
    A, c = _field()
    y, u = _linear_field(1, 500, A, c)
    _, hist = train_policy(y, u, "mse", optimizer="adam", iterations=400, lr=1e-2)
    assert hist["optimizer"] == "adam"
    assert hist["r2"] > 0.95


def test_normalisation_buffers_and_state_dict_round_trip():
    A, c = _field()
    y, u = _linear_field(1, 500, A, c)
    y[:, 3] = 0.7  # a constant feature: only centred
    policy, _ = train_policy(y, u, "mse", seed=0, iterations=40)
    std = y.std(0, unbiased=False)
    std[3] = 1.0
    torch.testing.assert_close(policy.x_mean, y.mean(0), rtol=0, atol=1e-14)
    torch.testing.assert_close(policy.x_std, std, rtol=1e-14, atol=0)
    torch.testing.assert_close(policy.u_mean, u.mean(0), rtol=0, atol=1e-16)
    torch.testing.assert_close(policy.u_scale, u.std(0, unbiased=False), rtol=1e-14, atol=0)

    buf = io.BytesIO()
    torch.save(policy.state_dict(), buf)
    buf.seek(0)
    sd = torch.load(buf, weights_only=True)
    for k in ("x_mean", "x_std", "u_mean", "u_scale"):
        assert torch.equal(sd[k], getattr(policy, k))
    clone = Policy.from_state_dict(sd)
    assert (clone.in_dim, clone.out_dim, clone.n_hidden) == (20, 14, 60)
    assert clone.x_mean.dtype == F64
    for k, v in policy.state_dict().items():
        assert torch.equal(clone.state_dict()[k], v), k
    y_test, _ = _linear_field(2, 30, A, c)
    assert torch.equal(policy_step(clone, y_test), policy_step(policy, y_test))


def test_forward_is_raw_steps():
    """forward = u_mean + u_scale * (W2 sigmoid(W1 (y - m)/s + b1) + b2), recomputed in numpy."""
    g = torch.Generator().manual_seed(5)
    policy = Policy(7, 4, hidden=5, seed=2)
    with torch.no_grad():
        policy.x_mean.copy_(torch.randn(7, generator=g, dtype=F64))
        policy.x_std.copy_(torch.rand(7, generator=g, dtype=F64) + 0.5)
        policy.u_mean.copy_(0.01 * torch.randn(4, generator=g, dtype=F64))
        policy.u_scale.copy_(0.01 * torch.rand(4, generator=g, dtype=F64) + 0.001)
    y = torch.randn(9, 7, generator=g, dtype=F64)
    sd = {k: v.numpy() for k, v in policy.state_dict().items()}
    z = (y.numpy() - sd["x_mean"]) / sd["x_std"]
    h = 1.0 / (1.0 + np.exp(-(z @ sd["hidden.weight"].T + sd["hidden.bias"])))
    expected = sd["u_mean"] + sd["u_scale"] * (h @ sd["out.weight"].T + sd["out.bias"])
    np.testing.assert_allclose(policy(y).detach().numpy(), expected, rtol=1e-13, atol=1e-17)


def test_seeded_init():
    a, b, c = Policy(10, seed=0), Policy(10, seed=0), Policy(10, seed=1)
    assert torch.equal(a.hidden.weight, b.hidden.weight)
    assert torch.equal(a.out.bias, b.out.bias)
    assert not torch.equal(a.hidden.weight, c.hidden.weight)
    bound = 1.0 / np.sqrt(10)
    assert a.hidden.weight.abs().max().item() <= bound


def test_training_is_deterministic():
    A, c = _field()
    y, u = _linear_field(1, 200, A, c)
    p1, h1 = train_policy(y, u, "mse", seed=7, iterations=60)
    p2, h2 = train_policy(y, u, "mse", seed=7, iterations=60)
    p3, _ = train_policy(y, u, "mse", seed=8, iterations=60)
    for k, v in p1.state_dict().items():
        assert torch.equal(v, p2.state_dict()[k]), k
    assert h1["objective"] == h2["objective"]
    assert not torch.equal(p1.hidden.weight, p3.hidden.weight)


def test_policy_step_dtype_and_shape():
    A, c = _field()
    y, u = _linear_field(1, 100, A, c)
    policy, _ = train_policy(y, u, "mse", iterations=20)
    y32 = y[:5].float()
    step = policy_step(policy, y32)
    assert step.shape == (5, 14) and step.dtype == torch.float32
    assert not step.requires_grad
    ref = policy(y32.double()).detach().float()
    assert torch.equal(step, ref)
    with pytest.raises(ValueError):
        policy_step(policy, y[0])
    with pytest.raises(ValueError):
        policy_step(policy, y[:, :5])


def test_bad_arguments():
    A, c = _field()
    y, u = _linear_field(1, 50, A, c)
    with pytest.raises(ValueError):
        train_policy(y, u, "l1")
    with pytest.raises(ValueError):
        train_policy(y, u[:40])
    with pytest.raises(ValueError):
        train_policy(y, u, optimizer="sgd")
    bad = y.clone()
    bad[0, 0] = float("nan")
    with pytest.raises(ValueError):
        train_policy(bad, u)
    sd = Policy(5).state_dict()
    del sd["u_scale"]
    with pytest.raises(ValueError, match="u_scale"):
        Policy.from_state_dict(sd)
