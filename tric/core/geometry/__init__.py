"""Batched, differentiable signed distances: primitives, capsules and the robot's collision model.

These are the distances behind the collision term of the controllers' prior cost
:math:`C_\\text{prior}(q)` in Eq. (8) and the teacher's "collisions" task.

Conventions
-----------
* A signed distance is negative inside (penetration), positive outside.
* Points are ``(..., 3)`` tensors; every function broadcasts over any leading batch dims and
  works in float32 and float64 (the dtype of its inputs).
* A primitive is given by its world pose ``(..., 4, 4)`` and its size ``(..., 3)`` with the
  URDF conventions of :class:`tric.core.robot.CollisionPrimitive`: sphere ``(r, -, -)``, box
  ``(sx, sy, sz)`` full edge lengths, cylinder ``(r, length, -)`` with its axis along the
  primitive's local z. Shape codes: :data:`SPHERE`, :data:`BOX`, :data:`CYLINDER`.
* A capsule is a segment ``a -> b`` plus a radius.

Accuracy of the capsule distances
---------------------------------
Capsule-sphere, capsule-plane and capsule-capsule distances are exact (closed form).
Capsule-box and capsule-cylinder distances minimise the primitive's signed distance along the
segment, :math:`f(t) = \\mathrm{sdf}(a + t(b - a))`, which is convex in ``t`` because the signed
distance of a convex body is a convex function. The search is a fixed number of vectorised
steps: ``iters`` rounds of an ``points``-point grid on the current bracket, each shrinking the
bracket around the best grid point to its two neighbours (for a convex ``f`` the minimiser stays
inside), then one parabolic step through the best point and its neighbours. The returned value
is ``f`` *evaluated* at the chosen ``t``, so it is never below the true distance, and it exceeds
it by at most ``L * h / 2`` with ``L = |b - a|`` and final grid spacing
``h = (1 / (points - 1)) * (2 / (points - 1)) ** (iters - 1)``: for the defaults (16 points,
4 rounds) ``h = 1.58e-4``, i.e. at most 7.9e-5 * L (2.4e-5 m for a 0.3 m segment). That bound is
reached only where ``f`` has a kink at its minimum (penetration, where the interior signed
distance is a max of planes); for a segment outside the body ``f`` is continuously
differentiable and the parabolic step brings the error to ~1e-9 m (measured in
``tests/test_geometry.py``). Gradients use the envelope theorem: ``t`` is treated as a
constant, so the gradient is the exact gradient of the distance at the chosen ``t``.

Performance
-----------
The hot path (:meth:`RobotCollisionModel.evaluate`) has no Python loop over capsules, pairs or
obstacles: index tensors are built once per pair layout, a scene's per-pair data once per scene
batch (:meth:`RobotCollisionModel.prepare`), the parts of the primitive formulas are computed
only for the shapes a scene has (:func:`_pick`), vectors are handled component-first
(``(3, ...)``, see the helpers) and the search uses one shared grid spacing per round. On the
2-core development machine under load, with ``torch.set_num_threads(1)``: one scene (3
obstacles + target, 247 pairs, FK given) 1.3-2 ms with the Jacobian; 30 scenes 5-11 ms.
With two intra-op threads small batches were 5-30x slower there.
"""

from tric.core.geometry._util import BOX, CYLINDER, SHAPE_CODES, SPHERE, shape_code
from tric.core.geometry.sdf import sdf_box, sdf_cylinder, sdf_plane, sdf_primitive, sdf_sphere
from tric.core.geometry.capsules import (
    capsule_box_distance,
    capsule_capsule_distance,
    capsule_cylinder_distance,
    capsule_plane_distance,
    capsule_primitive_distance,
    capsule_sphere_distance,
    segment_closest_params,
)
from tric.core.geometry.scene import CollisionDistances, CollisionScene, PreparedScene, Primitives
from tric.core.geometry.collision_model import CapsuleFit, RobotCollisionModel

__all__ = [
    "BOX",
    "CYLINDER",
    "SHAPE_CODES",
    "SPHERE",
    "shape_code",
    "sdf_box",
    "sdf_cylinder",
    "sdf_plane",
    "sdf_primitive",
    "sdf_sphere",
    "capsule_box_distance",
    "capsule_capsule_distance",
    "capsule_cylinder_distance",
    "capsule_plane_distance",
    "capsule_primitive_distance",
    "capsule_sphere_distance",
    "segment_closest_params",
    "CollisionDistances",
    "CollisionScene",
    "PreparedScene",
    "Primitives",
    "CapsuleFit",
    "RobotCollisionModel",
]
