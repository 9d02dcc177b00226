"""Builds seed 000's task-space laws (Cartesian, hybrid) from a robot model and a work cell."""

from __future__ import annotations

from vrc.controller.servo.errors import ServoError
from vrc.controller.servo.laws import ControlLaw, ServoLaw


def make_task_law(law: ControlLaw, model: object, cell: object | None) -> ServoLaw:
    """The ``law`` (CARTESIAN or HYBRID) on ``model`` (a Robot with ``cartesian`` gains) with
    the obstacles and contact of ``cell`` (None: an empty cell)."""
    if law is ControlLaw.PARALLEL:
        if getattr(model, "kinematic_class", "") != "fivebar":
            raise ServoError("the parallel law needs a closed-chain robot (--robot fivebar)")
        from vrc.controller.servo.parallel import ParallelLaw

        return ParallelLaw(model)
    if getattr(model, "kinematic_class", "") == "fivebar":
        raise ServoError(f"the {law.value} law is for serial arms; the five-bar runs the "
                         "joint-space laws and parallel")
    spec = getattr(model, "cartesian", None)
    if spec is None:
        raise ServoError(f"the {law.value} law needs a robot model with Cartesian gains")
    if law is ControlLaw.CARTESIAN:
        from vrc.controller.servo.cartesian import CartesianLaw
        from vrc.controller.servo.repulsion import ObstacleRepulsion

        repulsion = None
        if cell is not None and cell.obstacles:
            repulsion = ObstacleRepulsion(model, cell.obstacles, spec.repulsion_gain,
                                          spec.repulsion_exponent, spec.repulsion_cutoff,
                                          spec.link_radius)
        return CartesianLaw(model, spec, repulsion)
    if law is ControlLaw.HYBRID:
        if cell is None or cell.contact is None:
            raise ServoError("the hybrid law needs a work cell with a [contact] table "
                             "(the surface and the commanded force)")
        from vrc.controller.servo.hybrid import make_hybrid_law

        return make_hybrid_law(model, spec, cell)
    raise ServoError(f"no task-space law {law.value!r}")
