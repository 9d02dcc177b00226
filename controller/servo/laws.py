"""The four servo laws of DESIGN.md "Control modes" (seed 001, closed-loop control).

Each law maps one reference sample and one measured joint state to a :class:`ServoCommand`, once
per bus cycle. Position laws (CSP) leave the loop to the drive's position/velocity cascade; torque
laws (CST) close it here. All quantities are joint side, SI: rad, rad/s, rad/s², N·m.

The feed-forward, PD + gravity and computed-torque laws have two paths with the same results (to
rounding, 1e-10): Pinocchio through the model's methods (the reference, ``compiled=False``), and
compiled kernels (:mod:`vrc.controller.servo.law_kernels`) over the arrays of the model's own
``serial_chain()``, taken by default where the model offers one and numba is installed. Such a
law's ``compiled`` says which path it takes, and ``kernel`` is (law function, cfg, body, coef,
ws, sc) for a compiled caller (a bus-cycle loop in numba), None on the Pinocchio path.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, StrEnum

import numpy as np
from vrc.controller.servo.errors import ServoError
from vrc.controller.servo.model import ServoModel


class SetpointKind(Enum):
    """What the controller streams to the drives (the CiA 402 cyclic mode)."""

    POSITION = "csp"  # cyclic synchronous position (8): target position + optional offsets
    TORQUE = "cst"  # cyclic synchronous torque (10): target torque


class ControlLaw(StrEnum):
    """The ``--control`` choices; the value is the command-line spelling."""

    DECENTRALIZED = "decentralized"
    FEEDFORWARD = "feedforward"
    PD_GRAVITY = "pd-gravity"
    COMPUTED_TORQUE = "computed-torque"
    CARTESIAN = "cartesian"  # seed 000: operational-space law (controller/servo/cartesian.py)
    HYBRID = "hybrid"  # seed 000: constrained motion with a normal force (servo/hybrid.py)
    PARALLEL = "parallel"  # seed 000: partitioned law of a closed chain (servo/parallel.py)

    @property
    def is_joint_space(self) -> bool:
        """The four joint-space laws of seed 001 (they need no work cell)."""
        return self in JOINT_LAWS

    @property
    def setpoint(self) -> SetpointKind:
        """Position (CSP) for the two decentralized laws, torque (CST) for the centralized ones."""
        if self in (ControlLaw.DECENTRALIZED, ControlLaw.FEEDFORWARD):
            return SetpointKind.POSITION
        return SetpointKind.TORQUE

    @classmethod
    def parse(cls, text: str) -> ControlLaw:
        """The law named ``text``; raises :class:`ServoError` listing the valid names."""
        try:
            return cls(text)
        except ValueError:
            names = ", ".join(m.value for m in cls)
            raise ServoError(f"unknown control law {text!r} (choose one of {names})") from None


#: the joint-space laws (seed 001), in the order of the servo tables
JOINT_LAWS = (ControlLaw.DECENTRALIZED, ControlLaw.FEEDFORWARD, ControlLaw.PD_GRAVITY,
              ControlLaw.COMPUTED_TORQUE)


@dataclass(frozen=True)
class JointReference:
    """Desired joint motion at one instant: ``q`` rad, ``qd`` rad/s, ``qdd`` rad/s², each (n,)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


@dataclass(frozen=True)
class JointFeedback:
    """Measured joint state (from the drives' TPDOs): ``q`` rad, ``qd`` rad/s, each (n,)."""

    q: np.ndarray
    qd: np.ndarray


@dataclass(frozen=True)
class ServoCommand:
    """One cycle's set-points for all axes, joint side.

    ``position`` (n,) rad is the CSP target (for CST laws the reference, for traces only);
    ``velocity_offset`` (n,) rad/s is 0x60B1 in CSP; ``torque`` (n,) N·m is the CST target torque,
    or the CSP torque offset 0x60B2.
    """

    kind: SetpointKind
    position: np.ndarray
    velocity_offset: np.ndarray
    torque: np.ndarray


class ServoLaw:
    """Base class: ``update(ref, fb)`` once per cycle. Subclasses set ``law``."""

    law: ControlLaw
    #: the compiled law (function, cfg, body, coef, ws, sc), or None (see the module docstring)
    kernel: tuple | None = None

    @property
    def _kernel(self) -> tuple | None:
        """Former name of :attr:`kernel` (read by the block path of an earlier merge)."""
        return self.kernel

    def __init__(self, dof: int) -> None:
        self.dof = int(dof)
        self._zeros = np.zeros(self.dof)

    def update(self, ref: JointReference, fb: JointFeedback) -> ServoCommand:
        """The set-points for this cycle from reference ``ref`` and measured state ``fb``."""
        raise NotImplementedError

    def update_ahead(self, ref: JointReference, fb: JointFeedback, lead: float) -> ServoCommand:
        """:meth:`update` with ``fb`` first extrapolated ``lead`` s under q̈_d
        (:func:`~vrc.controller.servo.delay.predict_state`): what a torque law is given when
        ``ref`` is sampled ``lead`` s ahead. The compiled laws do both in one call."""
        from vrc.controller.servo.delay import predict_state

        return self.update(ref, predict_state(fb, lead, ref.qdd))


class DecentralizedLaw(ServoLaw):
    """Independent joint control: stream the reference position, the drives close the loops."""

    law = ControlLaw.DECENTRALIZED

    def update(self, ref: JointReference, fb: JointFeedback) -> ServoCommand:
        return ServoCommand(SetpointKind.POSITION, ref.q, self._zeros, self._zeros)

    def update_ahead(self, ref: JointReference, fb: JointFeedback, lead: float) -> ServoCommand:
        return self.update(ref, fb)  # the feedback is not used: nothing to extrapolate


class FeedforwardLaw(ServoLaw):
    """Independent joint control plus model feed-forward (seed 001): velocity offset q̇_d and torque
    offset g(q_d) + diag(B(q_d)) q̈_d, both computed from the reference only."""

    law = ControlLaw.FEEDFORWARD

    def __init__(self, model: ServoModel, compiled: bool | None = None) -> None:
        super().__init__(model.dof)
        self.model = model
        self.kernel = _compiled_law(model, compiled, "LAW_FEEDFORWARD")
        self.compiled = self.kernel is not None

    def update(self, ref: JointReference, fb: JointFeedback) -> ServoCommand:
        if self.kernel is not None:
            fn, cfg, body, coef, ws, sc = self.kernel
            tau = np.empty(self.dof)
            fn(cfg, body, coef, 0.0, ref.q, ref.qd, ref.qdd, ref.q, ref.qd, ws, sc, tau)
            return ServoCommand(SetpointKind.POSITION, ref.q, ref.qd, tau)
        # Only the diagonal of B: the seed compensates the decoupled part, not the couplings.
        tau = self.model.gravity(ref.q) + np.diagonal(self.model.mass_matrix(ref.q)) * ref.qdd
        return ServoCommand(SetpointKind.POSITION, ref.q, ref.qd, tau)

    def update_ahead(self, ref: JointReference, fb: JointFeedback, lead: float) -> ServoCommand:
        return self.update(ref, fb)  # from the reference only: nothing to extrapolate


class FrictionCompensation(Enum):
    """Which velocity a torque law's friction term (the model's ``friction``) is evaluated at."""

    NONE = "none"  # no friction term (the seed's PD + gravity law)
    # q̇_d: follows the plan, so it does not chatter around q̇ = 0; but at rest it is zero, and
    # Coulomb friction then holds the arm short of a set point (or lets it creep slowly).
    DESIRED = "desired"
    # q̇: exact while moving; around q̇ = 0 its sign, taken from a sampled and delayed q̇,
    # pushes a resting arm into a drift.
    MEASURED = "measured"
    # q̇_r = q̇_d + Λ e with Λ = K_P / K_D (per joint): the plan's velocity while tracking, and
    # at rest a push towards the set point that the smoothed Coulomb law fades out as e → 0,
    # so the arm closes a friction-held error at the rate Λ instead of stopping short.
    REFERENCE = "reference"


def _friction_velocity(
    mode: FrictionCompensation, ref: JointReference, fb: JointFeedback, rate: np.ndarray
) -> np.ndarray | None:
    """The velocity (n,) rad/s to evaluate friction at for ``mode`` (None: no friction term)."""
    if mode is FrictionCompensation.REFERENCE:
        return ref.qd + rate * (ref.q - fb.q)
    if mode is FrictionCompensation.DESIRED:
        return ref.qd
    if mode is FrictionCompensation.MEASURED:
        return fb.qd
    return None


class _TorqueLaw(ServoLaw):
    """A centralized (CST) law with a compiled path: :attr:`kernel` when the model offers it,
    else the Pinocchio path ``_update`` (its reference)."""

    def update(self, ref: JointReference, fb: JointFeedback) -> ServoCommand:
        return self.update_ahead(ref, fb, 0.0) if self.kernel is not None \
            else self._update(ref, fb)

    def update_ahead(self, ref: JointReference, fb: JointFeedback, lead: float) -> ServoCommand:
        if self.kernel is None:
            return super().update_ahead(ref, fb, lead)
        fn, cfg, body, coef, ws, sc = self.kernel
        tau = np.empty(self.dof)
        fn(cfg, body, coef, lead, ref.q, ref.qd, ref.qdd, fb.q, fb.qd, ws, sc, tau)
        return ServoCommand(SetpointKind.TORQUE, ref.q, self._zeros, tau)

    def _update(self, ref: JointReference, fb: JointFeedback) -> ServoCommand:
        raise NotImplementedError


class PdGravityLaw(_TorqueLaw):
    """τ = K_P e + K_D ė + g(q) with e = q_d − q (seed 001); ``gravity=False`` gives plain PD.

    ``kp`` (n,) N·m/rad, ``kd`` (n,) N·m·s/rad, joint side. ``friction`` adds the model's
    friction torque (default at the reference velocity, see :class:`FrictionCompensation`), so
    that Coulomb friction does not leave a dead band of F_c / K_P; ``NONE`` is the seed's law.
    """

    law = ControlLaw.PD_GRAVITY

    def __init__(
        self,
        model: ServoModel,
        kp: np.ndarray,
        kd: np.ndarray,
        gravity: bool = True,
        friction: FrictionCompensation = FrictionCompensation.REFERENCE,
        compiled: bool | None = None,
    ) -> None:
        super().__init__(model.dof)
        self.model = model
        self.kp = _gain(kp, self.dof, "kp")
        self.kd = _gain(kd, self.dof, "kd")
        self.gravity = gravity
        self.friction = FrictionCompensation(friction)
        self.rate = self.kp / np.maximum(self.kd, 1e-9)
        self.kernel = _compiled_law(model, compiled, "LAW_PD_GRAVITY", self, gravity)
        self.compiled = self.kernel is not None

    def _update(self, ref: JointReference, fb: JointFeedback) -> ServoCommand:
        """The Pinocchio path (the reference of the compiled one)."""
        tau = self.kp * (ref.q - fb.q) + self.kd * (ref.qd - fb.qd)
        if self.gravity:
            tau = tau + self.model.gravity(fb.q)
        v_f = _friction_velocity(self.friction, ref, fb, self.rate)
        if v_f is not None:
            tau = tau + self.model.friction(v_f)
        return ServoCommand(SetpointKind.TORQUE, ref.q, self._zeros, tau)


class ComputedTorqueLaw(_TorqueLaw):
    """Inverse dynamics control (seed 001): τ = B(q) v + C(q,q̇)q̇ + g(q) (+ friction), with
    v = q̈_d + K_D ė + K_P e, so that an exact model leaves ë + K_D ė + K_P e = 0.

    ``kp`` (n,) 1/s², ``kd`` (n,) 1/s. The law is one inverse-dynamics call at (q, q̇, v), whose
    friction term is then moved to the velocity ``friction`` selects (default: the reference
    velocity q̇_d + (K_P/K_D) e, see :class:`FrictionCompensation`).
    """

    law = ControlLaw.COMPUTED_TORQUE

    def __init__(
        self,
        model: ServoModel,
        kp: np.ndarray,
        kd: np.ndarray,
        friction: FrictionCompensation = FrictionCompensation.REFERENCE,
        compiled: bool | None = None,
    ) -> None:
        super().__init__(model.dof)
        self.model = model
        self.kp = _gain(kp, self.dof, "kp")
        self.kd = _gain(kd, self.dof, "kd")
        self.friction = FrictionCompensation(friction)
        self.rate = self.kp / np.maximum(self.kd, 1e-9)
        # A model that also offers its rigid-body part (controller.model.Robot: ``rnea`` and the
        # reflected rotor inertia ``armature``) saves computing friction(q̇) only to remove it.
        rnea, armature = getattr(model, "rnea", None), getattr(model, "armature", None)
        self._rigid = (rnea, np.asarray(armature, float)) if rnea and armature is not None else None
        # the compiled law is this rigid-body path (a model offering serial_chain() has rnea)
        if self._rigid is None and compiled:
            raise ServoError("no compiled servo law for this model (it offers no rnea)")
        self.kernel = _compiled_law(model, compiled if self._rigid is not None else False,
                                     "LAW_COMPUTED_TORQUE", self)
        self.compiled = self.kernel is not None

    def _update(self, ref: JointReference, fb: JointFeedback) -> ServoCommand:
        """The Pinocchio path (the reference of the compiled one)."""
        e = ref.q - fb.q
        v = ref.qdd + self.kd * (ref.qd - fb.qd) + self.kp * e
        if self.friction is FrictionCompensation.REFERENCE:  # (_friction_velocity, e reused)
            v_f = ref.qd + self.rate * e
        else:
            v_f = _friction_velocity(self.friction, ref, fb, self.rate)
        if self._rigid is not None:
            rnea, armature = self._rigid
            tau = rnea(fb.q, fb.qd, v) + armature * v
            if v_f is not None:
                tau = tau + self.model.friction(v_f)
            return ServoCommand(SetpointKind.TORQUE, ref.q, self._zeros, tau)
        tau = self.model.inverse_dynamics(fb.q, fb.qd, v)  # includes friction(q̇)
        if self.friction is not FrictionCompensation.MEASURED:
            tau = tau - self.model.friction(fb.qd)
            if v_f is not None:
                tau = tau + self.model.friction(v_f)
        return ServoCommand(SetpointKind.TORQUE, ref.q, self._zeros, tau)


def make_law(law: ControlLaw | str, model: ServoModel, gains: object | None = None,
             cell: object | None = None, compiled: bool | None = None) -> ServoLaw:
    """Build ``law`` on ``model`` with default gains from ``gains`` (a robot's ``gains`` record
    with ``pd_kp``, ``pd_kd``, ``ct_kp``, ``ct_kd``; defaults to ``model.gains``). The Cartesian
    and hybrid laws take their gains from ``model.cartesian`` and obstacles and contact from
    the work ``cell`` (:class:`controller.cell.Cell`). ``compiled``: the joint laws' compiled
    path (None: where the model offers it, see :func:`_compiled_law`; False: Pinocchio)."""
    law = ControlLaw.parse(law) if isinstance(law, str) else law
    if not law.is_joint_space:
        from vrc.controller.servo.task_laws import make_task_law

        return make_task_law(law, model, cell)
    if law is ControlLaw.DECENTRALIZED:
        return DecentralizedLaw(model.dof)
    if law is ControlLaw.FEEDFORWARD:
        return FeedforwardLaw(model, compiled=compiled)
    g = gains if gains is not None else getattr(model, "gains", None)
    if g is None:
        raise ServoError(f"the {law.value} law needs gains and the model has none")
    if law is ControlLaw.PD_GRAVITY:
        return PdGravityLaw(model, g.pd_kp, g.pd_kd, compiled=compiled)
    return ComputedTorqueLaw(model, g.ct_kp, g.ct_kd, compiled=compiled)


def _compiled_law(model: ServoModel, compiled: bool | None, code: str,
                  law: ServoLaw | None = None, gravity: bool = True) -> tuple | None:
    """The compiled kernel of a law and its arrays (kernel, cfg, body, coef, ws, sc), built from
    the model's own :meth:`serial_chain` (the description the drives' compiled plant gets), or
    None for the Pinocchio path: ``compiled`` False, a model that is no serial chain of
    revolute-Z joints (no ``serial_chain``, or it returns None), or no numba (``compiled`` True
    then raises :class:`ServoError`). ``code`` names the ``LAW_*`` constant; ``law`` gives the
    gains (``kp``, ``kd``, ``rate``) and ``friction`` mode of the torque laws."""
    if compiled is False:
        return None
    chain_of = getattr(model, "serial_chain", None)
    chain = chain_of() if callable(chain_of) else None
    kernels = None
    if chain is not None:
        # Imported here: a decentralized run neither loads nor compiles the law kernels.
        from vrc.controller.servo import law_kernels

        kernels = law_kernels if law_kernels.AVAILABLE else None
    if kernels is None:
        if compiled:
            why = "no numba" if chain is not None else "the model is not a revolute serial chain"
            raise ServoError(f"no compiled servo law for this model ({why})")
        return None
    mode = getattr(kernels, f"FRICTION_{law.friction.name}") if law is not None \
        else kernels.FRICTION_NONE
    cfg, body, coef = kernels.pack(chain, getattr(kernels, code),
                                   *((law.kp, law.kd, law.rate) if law is not None else ()),
                                   friction=mode, gravity=gravity)
    fn = {kernels.LAW_FEEDFORWARD: kernels.feedforward_torque,
          kernels.LAW_PD_GRAVITY: kernels.pd_gravity_torque,
          kernels.LAW_COMPUTED_TORQUE: kernels.computed_torque}[int(cfg[kernels.CFG_LAW])]
    ws, sc = kernels.workspace(model.dof)
    # Compile (or load from numba's cache) now, not in the first bus cycle (a threaded bus
    # would miss its deadline): one call on zeros with the argument types of every later call.
    z = np.zeros(model.dof)
    fn(cfg, body, coef, 0.0, z, z, z, z, z, ws, sc, np.empty(model.dof))
    return (fn, cfg, body, coef, ws, sc)


def _gain(value: np.ndarray, dof: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(dof, float(arr))
    if arr.shape != (dof,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ServoError(f"gain {name} must be {dof} finite non-negative numbers, got {value!r}")
    return arr
