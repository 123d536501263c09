"""Offending samples: the learned controller's own rollouts as extra negatives (optional).

Sec. 3.3 notes that discriminative training would ideally compare each demonstration state
with the *most offending* answer, Eq. (6), the configuration the current cost wrongly prefers,
and that finding it needs calls to the robot simulator; TRIC replaces it by the noisy samples
of Eq. (12). With ``train.offending_rounds = R > 0`` tric does both: after training on the
noisy samples it rolls the learned controller out on the training scenes from the home
posture, adds ``offending_states`` of each rollout's recorded states to every step of that
scene's demonstration as extra samples, weighted by Eq. (14) like the noisy ones (distance to
the demonstration ahead in time: a rollout state on the demonstrated path costs little, a
spurious resting place far from it a lot), and trains again; R times. With R = 0 (the
default) training is the paper's.

Measured (validation, seeds 0-2, defaults otherwise): one round with 10 states makes TRIC fail
(grasp error 0.98, 1.00, 0.97 against 0.144, 0.072, 0.049 without): rollout states far from the
demonstrations get Eq. (14) weights several times those of the noisy samples and dominate L_n.
An experiment, not a recommended setting.

``train.offending_at=final_step`` (session 18) weighs each rollout state only at its demonstration's last step, by
its distance from the demonstrated end (Eq. (6)-(7): the demonstrated answer against the controller's). With the
rollout's end alone (``offending_states=1``), one round and weights 3, 10 or 30 (``offending_weight``), and two rounds
at 10, ``experiment=cylinder`` grasps 94, 92, 98 and 88 of 140 development scenes (seeds 0-6 on ``cylinder_dev``)
against 127 without (``benchmarks/cylinder_checks_3.sh``): the lying cylinders it was meant for fail less often,
and the upright ones fail instead. ``offending_keep=best`` keeps, per restart, the round whose controller ends
closest to the demonstrations (round 0, the paper's fit, included): with weights 3, 10 and 30 and ``planner=starts``
it grasps 132, 138 and 138 of 140, against 139 with the planner alone (``benchmarks/cylinder_checks_4.sh``).
"""

from __future__ import annotations

import torch

from tric.methods.tric.loss import Steps, sample_weights


def recorded_states(ro, record_every: int, count: int) -> torch.Tensor:
    """(N, count, 14) states of a rollout ``ro`` (its recorded states every ``record_every`` cycles), evenly spread in
    time, the end included (``count = 1``: the end alone, where the controller came to rest)."""
    rec = ro.recorded(record_every)  # (N, T+1, 14)
    last = rec.shape[1] - 1
    idx = torch.linspace(1 if count > 1 else last, last, count).round().long().unique()
    return rec[:, idx]


def augment(steps: Steps, ds, pre, states: torch.Tensor, features, at: str = "every_step", weight: float = 1.0) -> Steps:
    """``steps`` with ``states`` (N, K, 14) of demonstration i's scene added to each of its steps.

    ``at="every_step"``: every step of demonstration i gets the states, weighted by Eq. (14).
    ``at="final_step"``: only its last step ``t = T_i`` weighs them (weight ``||q_{T_i} - q||``, Eq. (14) at
    ``t = T_i``); the others carry them with weight 0. This is Eq. (6)-(7)'s comparison of the demonstrated answer
    (the grasp) with the controller's: a rollout that ends on the grasp costs nothing, one that rests elsewhere is
    pushed above the grasp, and no step of the approach is ranked below where the controller came to rest.
    ``weight`` multiplies the added samples' weights.

    Parameters
    ----------
    steps : Steps
        Built by :meth:`tric.runs.dataset.DemoSet.steps` from ``ds`` (steps of demonstration ``i`` carry
        ``demo == i``).
    ds : DemoSet
    pre : FeaturePreprocessor
    states : (N, K, 14) tensor
    features : TaskFeatures
    """
    N, K, n = states.shape
    from tric.core.scenes import batch, parse_scenes

    obj = batch(parse_scenes({"scenes": ds.scenes}), dtype=states.dtype).target_pose  # (N, 4, 4)
    y = features.features_batched(states.reshape(-1, n), obj.repeat_interleave(K, 0)).reshape(N, K, -1)
    y = pre.transform(y).to(steps.y_noise.dtype)
    T = ds.q.shape[1] - 1
    q_extra = states.unsqueeze(1).expand(N, T, K, n).to(ds.q.dtype)
    eps = sample_weights(ds.q, q_extra, ds.lengths).to(steps.eps.dtype)  # (N, T, K)
    if at == "final_step":
        last = torch.arange(1, T + 1)[None, :] == ds.lengths[:, None]  # (N, T): t = T_i
        eps = torch.where(last[:, :, None], eps, torch.zeros((), dtype=eps.dtype))
    elif at != "every_step":
        raise ValueError(f"augment: at must be 'every_step' or 'final_step', got {at!r}")
    eps = float(weight) * eps
    return Steps(steps.y, steps.J, steps.dq, torch.cat([steps.y_noise, y[steps.demo]], 1),
                 torch.cat([steps.eps, eps[steps.demo, steps.t - 1]], 1), steps.demo, steps.t)

