"""The cost f of Eqs. (19)-(20), the loss terms of Eqs. (11), (15), (16) and the weights of Eq. (14)."""

import math

import pytest
import torch
import torch.nn.functional as F
from torch.autograd import gradcheck

from tric.methods.tric.cost import Cost
from tric.methods.tric.loss import Steps, l1_norm, loss_g, loss_n, sample_weights, tric_loss

f64 = torch.float64


def random_steps(S=7, M=5, D=6, n=4, seed=0, dtype=f64):
    g = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.rand(*s, generator=g, dtype=dtype)
    return Steps(y=r(S, D), J=torch.randn(S, D, n, generator=g, dtype=dtype), dq=torch.randn(S, n, generator=g, dtype=dtype),
                 y_noise=r(S, M, D), eps=r(S, M), demo=torch.arange(S) % 3, t=torch.arange(S) // 3 + 1)


def reference_f(y, W1, b, W2, W3):
    """Eq. (20) written out with the paper's sign: z = 1 / (1 + exp(-(W1 y + b)))."""
    z = 1.0 / (1.0 + torch.exp(-(y @ W1.T + b)))
    return z @ W2 + y @ W3


class Wrapper(torch.nn.Module):
    """Lets gradcheck vary the cost parameters through ``torch.func.functional_call``."""

    def __init__(self, cost, fn):
        super().__init__()
        self.cost, self.fn = cost, fn

    def forward(self, *args):
        return self.fn(self.cost, *args)


def param_fn(cost, fn, *args):
    names = [n for n, _ in cost.named_parameters()]
    wrap = Wrapper(cost, fn)

    def call(*params):
        return torch.func.functional_call(wrap, {f"cost.{k}": p for k, p in zip(names, params)}, args)

    inputs = tuple(p.detach().clone().requires_grad_(True) for _, p in cost.named_parameters())
    return call, inputs


# ---------------------------------------------------------------- Cost


@pytest.mark.parametrize("K", [0, 5])
def test_forward_matches_formula(K):
    cost = Cost(6, K, seed=3)
    y = torch.rand(4, 3, 6, dtype=f64, generator=torch.Generator().manual_seed(1))
    f = cost(y)
    assert f.shape == (4, 3)
    if K == 0:
        ref = y @ cost.W3
        assert cost.W1 is None and cost.W2 is None and cost.b is None
        assert set(cost.state_dict()) == {"W3"}
    else:
        ref = reference_f(y, cost.W1, cost.b, cost.W2, cost.W3)
    torch.testing.assert_close(f, ref, rtol=0, atol=1e-14)
    assert cost(y[0, 0]).shape == ()


@pytest.mark.parametrize("K", [0, 5])
def test_grad_y_matches_autograd(K):
    cost = Cost(6, K, seed=1)
    y = torch.rand(9, 6, dtype=f64, generator=torch.Generator().manual_seed(2), requires_grad=True)
    (auto,) = torch.autograd.grad(cost(y).sum(), y)
    torch.testing.assert_close(cost.grad_y(y), auto, rtol=0, atol=1e-14)
    # and against the reference formula (independent of the hand-written backward)
    if K:
        yy = y.detach().clone().requires_grad_(True)
        (ref,) = torch.autograd.grad(reference_f(yy, cost.W1, cost.b, cost.W2, cost.W3).sum(), yy)
        torch.testing.assert_close(cost.grad_y(y), ref, rtol=0, atol=1e-14)


def test_grad_q_is_gradient_of_f_of_phi():
    """Eq. (10): grad_q(phi(q), dphi/dq) equals d(f o phi)/dq by autograd through phi."""
    g = torch.Generator().manual_seed(5)
    A = torch.randn(8, 4, generator=g, dtype=f64)
    c = torch.randn(8, generator=g, dtype=f64)
    phi = lambda q: torch.sigmoid(q @ A.T + c) ** 2
    cost = Cost(8, 3, seed=2)
    q = torch.randn(5, 4, generator=g, dtype=f64, requires_grad=True)
    (auto,) = torch.autograd.grad(cost(phi(q)).sum(), q)
    J = torch.stack([torch.autograd.functional.jacobian(phi, qi) for qi in q.detach()])
    torch.testing.assert_close(cost.grad_q(phi(q.detach()), J), auto, rtol=0, atol=1e-13)


def test_forward_backward_gradcheck():
    """The hand-written backward of the fused forward pass, in y and in every parameter."""
    cost = Cost(5, 3, seed=4)
    y = torch.rand(6, 5, dtype=f64, generator=torch.Generator().manual_seed(0), requires_grad=True)
    names = [n for n, _ in cost.named_parameters()]
    wrap = Wrapper(cost, lambda c, z: c(z))

    def fn(yy, *params):
        return torch.func.functional_call(wrap, {f"cost.{k}": p for k, p in zip(names, params)}, (yy,))

    params = tuple(p.detach().clone().requires_grad_(True) for p in cost.parameters())
    assert gradcheck(fn, (y, *params))
    assert gradcheck(fn, (y.detach(), *params))  # no gradient in y requested (the L_n hot path)


def _values_and_grads(cost, y):
    params = list(cost.parameters())
    f = cost(y)
    grads = torch.autograd.grad((f * torch.linspace(-1.0, 2.0, f.numel(), dtype=f.dtype)).sum(), params)
    return [f.detach(), *grads]


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("N", [3 * 2304 + 16 * 63, 3 * 2304 + 1000, 3 * 2304 + 13, 2304 + 1])
def test_sample_blocks_give_the_whole_products_bits(monkeypatch, dtype, N):
    """Above SAMPLE_BLOCK rows the forward and backward run block by block (element-wise steps inside the
    blocks only where N is a whole number of vector steps): the value and every weight gradient keep the
    bits of the whole products (SAMPLE_BLOCK raised above N), on the fit's shapes (D = 96, K = 30)."""
    import tric.methods.tric.cost as cost_module

    cost = Cost(96, 30, seed=7, dtype=dtype)
    y = torch.rand(N, 96, generator=torch.Generator().manual_seed(N), dtype=torch.float64).to(dtype)
    calls = []
    blocks = cost_module._blocks
    monkeypatch.setattr(cost_module, "_blocks", lambda n: calls.append(n) or blocks(n))
    blocked = _values_and_grads(cost, y)
    assert calls == [N, N]  # forward and backward ran by blocks
    assert [b.stop - b.start for b in blocks(N)] == {7920: [2304] * 3 + [1008], 7912: [2304] * 3 + [1000],
                                                     6925: [2304] * 2 + [2317], 2305: [2305]}[N]
    monkeypatch.setattr(cost_module, "SAMPLE_BLOCK", 10 ** 9)
    whole = _values_and_grads(cost, y)
    for name, a, b in zip(["f", "W1", "b", "W2", "W3"], blocked, whole):
        assert torch.equal(a, b), name


def test_sample_blocks_gradcheck(monkeypatch):
    """The blocked backward (blocks of 48 rows here, with and without block-wise element-wise steps)."""
    import tric.methods.tric.cost as cost_module

    monkeypatch.setattr(cost_module, "SAMPLE_BLOCK", 48)
    for N in (160, 157):
        cost = Cost(5, 3, seed=4)
        y = torch.rand(N, 5, dtype=f64, generator=torch.Generator().manual_seed(N), requires_grad=True)
        params = tuple(p.detach().clone().requires_grad_(True) for p in cost.parameters())
        names = [n for n, _ in cost.named_parameters()]
        wrap = Wrapper(cost, lambda c, z: c(z))

        def fn(yy, *ps):
            return torch.func.functional_call(wrap, {f"cost.{k}": p for k, p in zip(names, ps)}, (yy,))

        assert gradcheck(fn, (y, *params))
        assert gradcheck(fn, (y.detach(), *params))


def test_scores_and_l1_parameters():
    cost = Cost(6, 4, seed=7)
    s = cost.scores()
    ref = torch.tensor([sum(abs(cost.W1[k, j].item()) * abs(cost.W2[k].item()) for k in range(4))
                        + abs(cost.W3[j].item()) for j in range(6)], dtype=f64)
    torch.testing.assert_close(s, ref, rtol=1e-14, atol=0)
    assert [p.shape for p in cost.l1_parameters()] == [(4, 6), (4,), (6,)]
    torch.testing.assert_close(Cost(6, 0, seed=7).scores(), Cost(6, 0, seed=7).W3.detach().abs())


@pytest.mark.parametrize("K", [0, 4])
def test_normalize_keeps_grad_direction(K):
    cost = Cost(6, K, seed=9)
    st = random_steps(D=6)
    g0 = cost.grad_q(st.y, st.J).detach()
    f0 = cost(st.y).detach()
    c = cost.normalize_()
    expected = cost.W3.abs().sum() + (cost.W2.abs().sum() if K else 0)
    assert abs(float(expected.detach()) - 1.0) < 1e-14
    g1 = cost.grad_q(st.y, st.J).detach()
    torch.testing.assert_close(F.cosine_similarity(g0, g1, dim=-1), torch.ones(st.S, dtype=f64), rtol=0, atol=1e-14)
    torch.testing.assert_close(g1 * c, g0, rtol=1e-12, atol=1e-14)
    torch.testing.assert_close(cost(st.y) * c, f0, rtol=1e-12, atol=1e-14)


def test_state_dict_roundtrip_and_errors():
    cost = Cost(6, 4, seed=2)
    sd = {k: v.clone() for k, v in cost.state_dict().items()}
    again = Cost.from_state_dict(sd, K=4, D=6)
    y = torch.rand(3, 6, dtype=f64)
    assert torch.equal(again(y), cost(y))
    lin = Cost(6, 0, seed=2)
    assert torch.equal(Cost.from_state_dict(lin.state_dict(), K=0, D=6)(y), lin(y))
    with pytest.raises(ValueError, match="keys"):
        Cost.from_state_dict(sd, K=0, D=6)
    with pytest.raises(ValueError, match="shape"):
        Cost.from_state_dict(sd, K=4, D=5)


def test_init_is_seeded_and_dtype_independent():
    a, b, c = Cost(10, 3, seed=1), Cost(10, 3, seed=1), Cost(10, 3, seed=2)
    assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters()))
    assert not torch.equal(a.W1, c.W1)
    a32 = Cost(10, 3, seed=1, dtype=torch.float32)
    assert a32.W1.dtype == torch.float32
    for p, q in zip(a.parameters(), a32.parameters()):
        torch.testing.assert_close(q.double(), p, rtol=0, atol=1e-7)
    assert float(a.W1.detach().abs().max()) <= 1 / math.sqrt(10) and float(a.W2.detach().abs().max()) <= 1 / math.sqrt(3)


# ---------------------------------------------------------------- loss terms


@pytest.mark.parametrize("K", [0, 3])
def test_gradcheck_loss_terms(K):
    st = random_steps(D=5)
    cost = Cost(5, K, seed=1)
    for fn, args in [
        (lambda c, y, yn, e: loss_n(c, y, yn, e), (st.y, st.y_noise, st.eps)),
        (lambda c, y, J, dq: loss_g(c, y, J, dq), (st.y, st.J, st.dq)),
        (lambda c: l1_norm(c), ()),
        (lambda c: l1_norm(c, smoothing=0.05), ()),
        (lambda c: tric_loss(c, st)["total"], ()),
        (lambda c: tric_loss(c, st, reduction="sum", l1_smoothing=1e-2)["objective"], ()),
    ]:
        call, params = param_fn(cost, fn, *args)
        assert gradcheck(call, params), fn


def test_loss_n_value_and_stability():
    st = random_steps()
    cost = Cost(st.D, 3, seed=0)
    with torch.no_grad():
        f, fn = cost(st.y), cost(st.y_noise)
        ref = torch.stack([sum(st.eps[s, m] * math.log1p(math.exp(float(f[s] - fn[s, m]))) for m in range(st.M))
                           for s in range(st.S)])
        torch.testing.assert_close(loss_n(cost, st.y, st.y_noise, st.eps), ref, rtol=1e-13, atol=0)
    # a huge margin: exp would overflow, softplus is linear there
    big = Cost(st.D, 0, seed=0)
    with torch.no_grad():
        big.W3.mul_(1e4)
    val = loss_n(big, st.y, st.y_noise, st.eps)
    assert torch.isfinite(val).all()
    d = (big(st.y)[:, None] - big(st.y_noise)).detach()
    torch.testing.assert_close(val.detach(), (st.eps * d.clamp_min(0)).sum(-1), rtol=1e-6, atol=1e-6)


def test_loss_g_is_cosine():
    st = random_steps()
    cost = Cost(st.D, 3, seed=0)
    g = cost.grad_q(st.y, st.J)
    torch.testing.assert_close(loss_g(cost, st.y, st.J, st.dq), F.cosine_similarity(g, st.dq, dim=-1),
                               rtol=0, atol=1e-14)
    # minus the gradient as step: cosine -1; a zero step: cosine 0 with finite weight gradient
    dq = -g.detach()
    dq[0] = 0.0
    val = loss_g(cost, st.y, st.J, dq)
    torch.testing.assert_close(val[1:], -torch.ones(st.S - 1, dtype=f64), rtol=0, atol=1e-14)
    assert float(val[0].detach()) == 0.0
    val.sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in cost.parameters())


def test_l1_excludes_bias_and_smoothing_bound():
    cost = Cost(6, 4, seed=3).requires_grad_(False)
    exact = l1_norm(cost)
    ref = cost.W1.abs().sum() + cost.W2.abs().sum() + cost.W3.abs().sum()
    torch.testing.assert_close(exact, ref, rtol=1e-15, atol=0)
    with torch.no_grad():
        cost.b.add_(10.0)
    assert float(l1_norm(cost)) == float(exact)
    mu = 1e-2
    n_weights = sum(p.numel() for p in cost.l1_parameters())
    gap = float(exact - l1_norm(cost, mu))
    assert 0.0 <= gap <= mu * n_weights


def test_tric_loss_reductions_and_switches():
    st = random_steps()
    cost = Cost(st.D, 3, seed=0)
    a = dict(alpha_n=2.0, alpha_g=0.4, alpha_w=1e-3)
    mean, tot = tric_loss(cost, st, **a), tric_loss(cost, st, **a, reduction="sum")
    ln = loss_n(cost, st.y, st.y_noise, st.eps).mean()
    lg = loss_g(cost, st.y, st.J, st.dq).mean()
    torch.testing.assert_close(mean["L_n"], ln)
    torch.testing.assert_close(mean["L_g"], lg)
    torch.testing.assert_close(mean["total"], 2.0 * ln + 0.4 * lg + 1e-3 * l1_norm(cost))
    torch.testing.assert_close(tot["total"] - 1e-3 * tot["L1"], st.S * (mean["total"] - 1e-3 * mean["L1"]))
    assert mean["objective"] is mean["total"]
    sm = tric_loss(cost, st, **a, l1_smoothing=1e-2)
    torch.testing.assert_close(sm["objective"], 2.0 * ln + 0.4 * lg + 1e-3 * l1_norm(cost, 1e-2))
    # alpha_g = 0: no L_g, no Jacobians needed
    no_j = Steps(**{**st.__dict__, "J": None})
    off = tric_loss(cost, no_j, alpha_g=0.0)
    assert "L_g" not in off
    torch.testing.assert_close(off["total"], 2.0 * ln + 1e-3 * l1_norm(cost))
    with pytest.raises(ValueError, match="Jacobians"):
        tric_loss(cost, no_j)
    with pytest.raises(ValueError, match="reduction"):
        tric_loss(cost, st, reduction="avg")


# ---------------------------------------------------------------- Steps


def test_steps_subset_select_and_validation():
    st = random_steps(S=9, M=5)
    sub = st.subset(st.demo == 1)
    assert sub.S == 3 and bool((sub.demo == 1).all())
    assert torch.equal(sub.y_noise, st.y_noise[st.demo == 1])
    idx = torch.tensor([4, 0])
    by_idx = st.subset(idx)
    assert torch.equal(by_idx.J, st.J[idx]) and torch.equal(by_idx.t, st.t[idx])
    sel = st.select_samples(2)
    assert sel.M == 2 and torch.equal(sel.eps, st.eps[:, :2]) and torch.equal(sel.y_noise, st.y_noise[:, :2])
    assert st.n_demos == 3
    f32 = st.to(torch.float32)
    assert f32.y.dtype == torch.float32 and f32.demo.dtype == torch.long
    with pytest.raises(ValueError, match="select_samples"):
        st.select_samples(6)
    with pytest.raises(ValueError, match="eps"):
        Steps(**{**st.__dict__, "eps": st.eps[:, :3]})
    with pytest.raises(ValueError, match="J"):
        Steps(**{**st.__dict__, "J": st.J[:, :, :2]})
    with pytest.raises(ValueError, match="mask"):
        st.subset(torch.ones(4, dtype=torch.bool))


# ---------------------------------------------------------------- Eq. (14)


def brute_force_weights(q_demo, q_noise, lengths):
    N, T, M, _ = q_noise.shape
    out = torch.zeros(N, T, M, dtype=q_demo.dtype)
    for i in range(N):
        for t in range(1, int(lengths[i]) + 1):
            for m in range(M):
                out[i, t - 1, m] = min(float(torch.linalg.vector_norm(q_demo[i, t + gam] - q_noise[i, t - 1, m]))
                                       for gam in range(int(lengths[i]) - t + 1))
    return out


def test_sample_weights_match_brute_force_with_varying_lengths():
    g = torch.Generator().manual_seed(0)
    N, T, M, n = 3, 6, 4, 5
    q_demo = torch.randn(N, T + 1, n, generator=g, dtype=f64).cumsum(1) * 0.1
    q_noise = q_demo[:, :-1, None] + 0.05 * torch.randn(N, T, M, n, generator=g, dtype=f64)
    lengths = torch.tensor([6, 3, 1])
    q_demo[1, 4:] = 99.0  # padding must be ignored
    eps = sample_weights(q_demo, q_noise, lengths)
    assert eps.shape == (N, T, M)
    torch.testing.assert_close(eps, brute_force_weights(q_demo, q_noise, lengths), rtol=1e-14, atol=1e-15)
    assert bool((eps[1, 3:] == 0).all()) and bool((eps[2, 1:] == 0).all())
    with pytest.raises(ValueError, match="lengths"):
        sample_weights(q_demo, q_noise, torch.tensor([7, 3, 1]))


def test_sample_weights_future_low_past_high():
    """A straight demonstration q_s = s * v: Eq. (14) measures the distance to the path *ahead*."""
    n, T, step = 14, 10, 0.1
    v = torch.zeros(n, dtype=f64)
    v[0] = 1.0
    q_demo = (torch.arange(T + 1, dtype=f64)[:, None] * step * v)[None]  # (1, T+1, n)
    t = 4  # samples of step t are drawn around q_{t-1}
    perp = torch.zeros(n, dtype=f64)
    perp[3] = 0.02
    samples = torch.stack([
        q_demo[0, t + 3],             # on the future path
        q_demo[0, t + 3] + perp,      # 2 cm off the future path
        q_demo[0, t - 1],             # the previous state itself
        q_demo[0, t - 3],             # further back in time
        q_demo[0, t - 3] + perp,
    ])
    q_noise = q_demo[0, :-1, None].repeat(1, 5, 1)[None].clone()
    q_noise[0, t - 1] = samples
    eps = sample_weights(q_demo, q_noise, torch.tensor([T]))[0, t - 1]
    assert float(eps[0]) < 1e-12
    assert abs(float(eps[1]) - 0.02) < 1e-12
    assert abs(float(eps[2]) - step) < 1e-12          # one step behind q_t
    assert abs(float(eps[3]) - 3 * step) < 1e-12      # distance to q_t, the nearest state ahead
    assert abs(float(eps[4]) - math.hypot(3 * step, 0.02)) < 1e-12
    assert float(eps[3]) > 10 * float(eps[1])
