"""Training the cost with L-BFGS (tric.methods.tric.fit) on synthetic problems with a known cost."""

import json
import math

import pytest
import torch

import tric.methods.tric.loss
from tric.methods.tric.cost import Cost
from tric.methods.tric.loss import Steps, loss_g, sample_weights, tric_loss
from tric.methods.tric.fit import TrainingError, active_features, train_cost

f64 = torch.float64


def synthetic_steps(N=6, T=15, M=20, D=16, n=14, sigma=0.05, step=0.05, n_true=3, min_len=10, seed=1):
    """Demonstrations that descend a known cost ``f*(y) = w*^T y`` with normalised steps.

    Features ``y = sigmoid(A q + c)`` of a 14-joint ``q`` (exact Jacobians); each demonstration
    starts at a random ``q_0`` and steps ``q_t = q_{t-1} - step * g / |g|`` with ``g`` the joint
    gradient of ``f*``, so the steps follow minus the gradient of ``f*``. Noisy samples and
    weights as Eqs. (12)-(14).
    """
    g = torch.Generator().manual_seed(seed)
    A = torch.randn(D, n, generator=g, dtype=f64) * (1.5 / math.sqrt(n))
    c = torch.randn(D, generator=g, dtype=f64) * 0.5
    w = torch.zeros(D, dtype=f64)
    w[torch.randperm(D, generator=g)[:n_true]] = torch.rand(n_true, generator=g, dtype=f64) + 0.5
    phi = lambda q: torch.sigmoid(q @ A.T + c)

    def jac(q):
        s = phi(q)
        return (s * (1 - s)).unsqueeze(-1) * A

    lengths = torch.randint(min_len, T + 1, (N,), generator=g)
    q = torch.zeros(N, T + 1, n, dtype=f64)
    q[:, 0] = torch.randn(N, n, generator=g, dtype=f64) * 0.5
    for t in range(1, T + 1):
        gq = (w @ jac(q[:, t - 1]))
        nxt = q[:, t - 1] - step * gq / gq.norm(dim=-1, keepdim=True)
        q[:, t] = torch.where((t <= lengths)[:, None], nxt, q[:, t - 1])
    qn = q[:, :-1, None, :] + sigma * torch.randn(N, T, M, n, generator=g, dtype=f64)
    eps = sample_weights(q, qn, lengths)
    valid = torch.arange(1, T + 1)[None, :] <= lengths[:, None]
    qt = q[:, 1:][valid]
    steps = Steps(y=phi(qt), J=jac(qt), dq=(q[:, 1:] - q[:, :-1])[valid], y_noise=phi(qn[valid]), eps=eps[valid],
                  demo=torch.arange(N)[:, None].expand(N, T)[valid], t=torch.arange(1, T + 1)[None, :].expand(N, T)[valid])
    return steps, w


@pytest.fixture(scope="module")
def wide():
    """Noise as wide as a step (sigma = step = 0.05): the paper's regime."""
    return synthetic_steps()


@pytest.fixture(scope="module")
def narrow():
    """Steps larger than the noise: demonstrations and noise are separable by the true cost."""
    return synthetic_steps(step=0.1, sigma=0.03)


def test_lg_towards_minus_one(wide):
    steps, _ = wide
    cost, hist = train_cost(steps, K=0, alpha_n=2.0, alpha_g=0.4, alpha_w=0.001, iterations=40)
    assert hist["L_g"][0] > -0.5  # the initial cost is not aligned with the demonstrations
    final = float(loss_g(cost, steps.y, steps.J, steps.dq).mean().detach())
    assert final < -0.9
    assert abs(final - hist["L_g"][-1]) < 1e-12


@pytest.mark.parametrize("K", [0, 4])
def test_discriminates_demonstrations_from_noise(narrow, K):
    steps, w_true = narrow
    # the true cost separates them (the test problem is sound)
    assert float((steps.y @ w_true)[:, None].lt(steps.y_noise @ w_true).double().mean()) > 0.99
    cost, hist = train_cost(steps, K, 2.0, 0.4, 0.001, iterations=30, seed=0)
    assert hist["L_n"][-1] < 0.1 * hist["L_n"][0]
    with torch.no_grad():
        frac = float(cost(steps.y)[:, None].lt(cost(steps.y_noise)).double().mean())
        at_init = Cost(steps.D, K, seed=0)
        frac0 = float(at_init(steps.y)[:, None].lt(at_init(steps.y_noise)).double().mean())
    assert frac > 0.95 and frac0 < 0.8
    assert hist["L_g"][-1] < -0.9
    # the strong-Wolfe line search never increases the minimised objective
    obj = hist["objective"]
    assert all(b <= a for a, b in zip(obj, obj[1:]))


def test_same_seed_same_weights(wide):
    steps, _ = wide
    a, ha = train_cost(steps, 4, 2.0, 0.4, 0.001, iterations=20, seed=3)
    b, hb = train_cost(steps, 4, 2.0, 0.4, 0.001, iterations=20, seed=3)
    c, _ = train_cost(steps, 4, 2.0, 0.4, 0.001, iterations=20, seed=4)
    assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters()))
    for key in ("L_n", "L_g", "L1", "objective", "grad_norm", "n_active", "func_evals"):
        assert ha[key] == hb[key], key
    assert not torch.equal(a.W1, c.W1)


@pytest.mark.parametrize("K", [0, 3])
def test_equals_one_plain_lbfgs_run(wide, K):
    """Stepping L-BFGS one iteration at a time (with cached evaluations) is the same algorithm."""
    steps, _ = wide
    n_it = 15
    cost, hist = train_cost(steps, K, 2.0, 0.4, 0.001, iterations=n_it, seed=1)
    ref = Cost(steps.D, K, seed=1)
    opt = torch.optim.LBFGS(ref.parameters(), lr=1, max_iter=n_it, max_eval=10**6, history_size=100,
                            line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = tric_loss(ref, steps, l1_smoothing=1e-3)["objective"]
        loss.backward()
        return loss

    opt.step(closure)
    assert hist["stop_reason"] == "max iterations" and len(hist["iteration"]) == n_it + 1
    state = opt.state[next(ref.parameters())]
    assert state["n_iter"] == n_it
    assert state["func_evals"] == hist["func_evals"][-1]  # no evaluation repeated
    for p, q in zip(cost.parameters(), ref.parameters()):
        torch.testing.assert_close(p, q, rtol=0, atol=1e-12)


def test_non_finite_input_raises(wide):
    steps, _ = wide
    bad = Steps(**{**steps.__dict__, "y_noise": steps.y_noise.clone()})
    bad.y_noise[2, 3, 1] = float("nan")
    with pytest.raises(TrainingError, match=r"Steps\.y_noise has 1 non-finite") as err:
        train_cost(bad, 0, 2.0, 0.4, 0.001)
    assert err.value.iteration == 0 and err.value.term == "input Steps.y_noise" and err.value.cost is None
    bad_eps = Steps(**{**steps.__dict__, "eps": steps.eps.clone()})
    bad_eps.eps[0, 0] = float("inf")
    with pytest.raises(TrainingError, match="eps"):
        train_cost(bad_eps, 0, 2.0, 0.4, 0.001)
    # Jacobians are not read when L_g is off
    bad_j = Steps(**{**steps.__dict__, "J": torch.full_like(steps.J, float("nan"))})
    _, hist = train_cost(bad_j, 0, 2.0, 0.0, 0.001, iterations=3)
    assert all(v is None for v in hist["L_g"])


def test_non_finite_value_mid_training_keeps_last_iterate(wide, monkeypatch):
    steps, _ = wide
    clean5, h5 = train_cost(steps, 2, 2.0, 0.4, 0.001, iterations=5)
    _, h10 = train_cost(steps, 2, 2.0, 0.4, 0.001, iterations=10)
    fail_at = h10["func_evals"][5] + 1  # the first evaluation made in iteration 6
    real, calls = tric.methods.tric.loss.loss_g, [0]

    def flaky(cost, y, J, dq):
        calls[0] += 1
        out = real(cost, y, J, dq)
        return out * float("nan") if calls[0] >= fail_at else out

    monkeypatch.setattr(tric.methods.tric.loss, "loss_g", flaky)
    with pytest.raises(TrainingError, match=r"L-BFGS iteration 6: the value of L_g is not finite") as err:
        train_cost(steps, 2, 2.0, 0.4, 0.001, iterations=10)
    e = err.value
    assert e.iteration == 6 and e.term == "L_g"
    assert "weights of iteration 5" in str(e)
    assert all(torch.equal(p, q) for p, q in zip(e.cost.parameters(), clean5.parameters()))
    assert e.history["iteration"] == list(range(6)) and e.history["L_n"] == h5["L_n"]


def test_non_finite_gradient_is_named(wide, monkeypatch):
    steps, _ = wide
    real = tric.methods.tric.loss.loss_g

    def nan_grad(cost, y, J, dq):
        # finite value, NaN weight gradient (sqrt of a negative number in the unused branch)
        hidden = torch.sqrt(-1.0 - (cost.W3 ** 2).sum())
        return real(cost, y, J, dq) + torch.where(torch.tensor(True), torch.zeros((), dtype=y.dtype), hidden)

    monkeypatch.setattr(tric.methods.tric.loss, "loss_g", nan_grad)
    with pytest.raises(TrainingError, match="at the initial point: the gradient of L_g is not finite") as err:
        train_cost(steps, 0, 2.0, 0.4, 0.001)
    assert err.value.iteration == 0 and err.value.term == "L_g"
    assert torch.equal(err.value.cost.W3, Cost(steps.D, 0, seed=0).W3)


def test_callback_history_and_grad_norm(wide):
    steps, _ = wide
    seen = []
    cost, hist = train_cost(steps, 3, 2.0, 0.4, 0.001, iterations=8,
                            callback=lambda it, terms, gn, na: seen.append((it, dict(terms), gn, na)))
    assert [s[0] for s in seen] == list(range(9)) == hist["iteration"]
    assert set(seen[0][1]) == {"L_n", "L_g", "L1", "total", "objective"}
    assert [s[2] for s in seen] == hist["grad_norm"] and [s[3] for s in seen] == hist["n_active"]
    assert seen[-1][3] == int(active_features(cost.scores()).sum())
    # the logged numbers are those of the returned weights, recomputed independently
    terms = tric_loss(cost, steps, l1_smoothing=1e-3)
    terms["objective"].backward()
    gn = math.sqrt(sum(float((p.grad ** 2).sum()) for p in cost.parameters()))
    assert abs(gn - hist["grad_norm"][-1]) <= 1e-10 * gn
    terms = {k: float(v.detach()) for k, v in terms.items()}
    for k in ("L_n", "L_g", "L1", "total", "objective"):
        assert abs(terms[k] - hist[k][-1]) <= 1e-12 * max(1.0, abs(hist[k][-1])), k
    assert terms["total"] > terms["objective"]  # smoothed L1 < exact L1
    json.dumps(hist)


def test_alpha_g_zero_needs_no_jacobians(wide):
    steps, _ = wide
    no_j = Steps(**{**steps.__dict__, "J": None})
    cost, hist = train_cost(no_j, 0, 2.0, 0.0, 0.001, iterations=30)
    assert all(v is None for v in hist["L_g"])
    assert hist["L_n"][-1] < 0.7 * hist["L_n"][0]
    with pytest.raises(ValueError, match="Jacobians"):
        train_cost(no_j, 0, 2.0, 0.4, 0.001)


def test_l1_weight_shrinks_the_cost(wide):
    steps, _ = wide
    weak, hw = train_cost(steps, 0, 2.0, 0.4, 0.001, iterations=30)
    strong, hs = train_cost(steps, 0, 2.0, 0.4, 0.05, iterations=30)
    assert hs["L1"][-1] < 0.5 * hw["L1"][-1]
    assert hs["n_active"][-1] <= hw["n_active"][-1]


def test_float32_training_agrees_with_float64(wide):
    steps, _ = wide
    c64, h64 = train_cost(steps, 0, 2.0, 0.4, 0.001, iterations=30)
    c32, h32 = train_cost(steps, 0, 2.0, 0.4, 0.001, iterations=30, dtype=torch.float32)
    assert c32.W3.dtype == torch.float32
    assert abs(h32["L_g"][-1] - h64["L_g"][-1]) < 0.01
    assert abs(h32["L_n"][-1] - h64["L_n"][-1]) < 0.01 * h64["L_n"][-1]


def test_active_features_rules():
    s = torch.tensor([1.0, 5.0, 0.0, 3.0, 1.0], dtype=f64)
    assert active_features(s, mass=0.8).tolist() == [False, True, False, True, False]  # 5 + 3 = 0.8 of 10
    assert active_features(s, mass=0.81).tolist() == [True, True, False, True, False]  # tie: lower index first
    assert int(active_features(s, mass=1.0).sum()) == 4
    assert active_features(s, relative=0.3).tolist() == [False, True, False, True, False]
    assert not active_features(torch.zeros(4)).any()
    with pytest.raises(ValueError):
        active_features(s, mass=0.0)


def test_bad_arguments():
    steps, _ = synthetic_steps(N=2, T=4, M=3, D=5, min_len=4)
    with pytest.raises(ValueError):
        train_cost(steps, -1, 2.0, 0.4, 0.001)
    with pytest.raises(ValueError):
        train_cost(steps, 0, 2.0, -0.4, 0.001)
    with pytest.raises(TrainingError, match="S = 0"):
        train_cost(steps.subset(steps.demo > 5), 0, 2.0, 0.4, 0.001)
