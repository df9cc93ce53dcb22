"""Forward dynamics of the hand with joint limits and finger contacts (Sec. 5).

See the package docstring (:mod:`handtrack.dynamics`) for the model and the API.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..model import N_DOF, N_GLOBAL, N_JOINTS, N_LINKS, N_PARTS, HandModel, default_shape
from . import _kernels
from .contacts import ContactPairs, capsule_radii, contact_pairs
from .rigid import (
    PinHand,
    build_pin_hand,
    force_from_pin,
    left_jacobian_fast,
    left_jacobian_inverse,
    pose_to_pin,
    rotation_from_quat,
    rotvec_from_quat,
    velocity_from_pin,
    velocity_map,
    velocity_to_pin,
)

__all__ = [
    "Contact",
    "DynState",
    "DynamicsConfig",
    "HandDynamics",
    "LinkWrench",
    "solve_constrained",
]

_MODES = ("second", "first")
_METRICS = ("damping", "mass", "identity")


@dataclass(frozen=True)
class DynamicsConfig:
    """Settings of :class:`HandDynamics`.

    Attributes
    ----------
    mode : {"second", "first"}
        ``"second"``: ``M v_dot + b(q, v) + D v = tau`` (mass and damping; the
        velocity carries over to the next frame). ``"first"``: the deformable-model
        law of Eq. (10), ``W q_dot = f_q`` (no inertia; ``W`` from ``metric``).
    dt : float, s
        One frame (one call of :meth:`HandDynamics.step`).
    substeps : int
        Integration steps per frame, each of ``dt / substeps`` (at least).
    max_step_angle : float, rad
        More integration steps are taken in a frame when its motion (the velocity
        now or after one free step) would turn a joint or the palm by more than this
        in one step (at most 16 per frame): the contact gaps are linearised over a
        step, so a finger moving fast would otherwise end a frame inside its
        neighbour. ``inf``: always ``substeps``.
    damping_time : float or array_like (26,), s
        Sets the diagonal damping ``D_k = M_kk(rest) / damping_time_k`` (in pinocchio's
        velocity coordinates, ``M`` at the rest pose of the current shape): with no
        force a DOF's speed decays on about this time scale. ``inf``: no damping.
    metric : {"damping", "mass", "identity"}
        First-order mode only. ``"damping"``: ``W = D`` (each DOF moves at its
        generalized force over its damping). ``"mass"``: ``W = T^-1/2 M(q) T^-1/2``
        with ``T = diag(damping_time)`` (the velocity a force builds in one damping
        time, coupled through the inertia). ``"identity"``: Eq. (10) literally,
        ``q_dot = f_q`` in our coordinates (times ``force_gain``; mixed units, mm and rad).
    force_gain : float
        Multiplies every external force (image forces come in px-based units).
    gravity : tuple of 3 floats, mm/s^2, world frame
        Zero by default: the paper moves the hand by image forces only.
    limits : bool
        Apply the joint-limit procedure (Sec. 5 steps 1-6).
    contacts : bool
        Keep neighbouring fingers from interpenetrating.
    release : bool
        After the limit procedure converges, unlock the joint whose constraint
        impulse would have to pull it onto its limit, and go on with the procedure
        (contacts never pull: their problem is solved with impulses ``>= 0``).
    limit_tol : float, rad
        A joint within this of a limit at the end of the step "keeps at its limit".
    contact_tol : float, mm
        Accuracy of the contact problem: predicted gaps ``>= -contact_tol``.
    max_solves : int
        Cap on the solves (Sec. 5 step 2) of one integration step.
    """

    mode: str = "second"
    dt: float = 1.0 / 30.0
    substeps: int = 1
    max_step_angle: float = 0.25
    damping_time: float | tuple = 0.1
    metric: str = "damping"
    force_gain: float = 1.0
    gravity: tuple = (0.0, 0.0, 0.0)
    limits: bool = True
    contacts: bool = True
    release: bool = True
    limit_tol: float = 1e-9
    contact_tol: float = 1e-6
    max_solves: int = 200

    def __post_init__(self):
        if self.mode not in _MODES:
            raise ValueError(f"mode must be one of {_MODES}, not {self.mode!r}")
        if self.metric not in _METRICS:
            raise ValueError(f"metric must be one of {_METRICS}, not {self.metric!r}")
        if not (self.dt > 0 and self.substeps >= 1 and self.max_step_angle > 0):
            raise ValueError("dt, max_step_angle must be > 0 and substeps >= 1")
        tau = np.broadcast_to(np.asarray(self.damping_time, float), (N_DOF,))
        if np.any(tau <= 0):
            raise ValueError("damping_time must be > 0 (inf for no damping)")
        if self.mode == "first" and self.metric == "damping" and not np.all(np.isfinite(tau)):
            raise ValueError("the first-order 'damping' metric needs a finite damping_time")


@dataclass(frozen=True)
class Contact:
    """An active finger-finger contact of the last integration step.

    Attributes
    ----------
    link_a, link_b : int
        The two phalanx links (``link_a`` on the finger nearer the thumb).
    normal : ndarray, shape (3,)
        World unit vector from ``point_b`` to ``point_a``.
    point_a, point_b : ndarray, shape (3,), mm
        Closest axis points at the start of the step, world frame.
    gap : float, mm
        Capsule gap at the start of the step (the step brings it to zero).
    impulse : float, mN s
        Normal impulse of the step (> 0: pushes the fingers apart); in the
        first-order mode the contact force times the step.
    """

    link_a: int
    link_b: int
    normal: np.ndarray
    point_a: np.ndarray
    point_b: np.ndarray
    gap: float
    impulse: float


@dataclass(frozen=True)
class LinkWrench:
    """Total force and torque on each link (Sec. 3.3), world frame.

    Matches :class:`handtrack.cues.forces.SegmentWrenches` (any object with these three
    attributes is accepted), in the world frame (= camera frame by default).

    Attributes
    ----------
    F : ndarray, shape (21, 3), mN
        ``sum_i f_i`` on each link.
    tau : ndarray, shape (21, 3), mN mm
        ``sum_i r_i x f_i`` with ``r_i = x_i - origin``.
    origin : ndarray, shape (21, 3), mm
        The point each link's torque is taken about.
    """

    F: np.ndarray
    tau: np.ndarray
    origin: np.ndarray


@dataclass(frozen=True)
class DynState:
    """State of the dynamic hand model at one time.

    Attributes
    ----------
    q : ndarray, shape (26,)
        Pose (docs/conventions.md).
    qd : ndarray, shape (26,), per second
        Its rate, ``d q / dt``. In the first-order mode the last velocity ``W^-1 f_q``.
    locked : ndarray, shape (20,), bool
        Joints fixed at a limit in the last integration step (Sec. 5 step 4).
    contacts : tuple of Contact
        Finger contacts active in the last integration step.
    passes : tuple of tuple of int
        The joints marked by each pass of Sec. 5 step 3 in the last integration step
        (at most one per finger per pass, from the palm outwards).
    n_solves : int
        Number of dynamics solves (Sec. 5 step 2) in the frame.
    n_steps : int
        Integration steps the frame took (``substeps`` or more, ``max_step_angle``).
    """

    q: np.ndarray
    qd: np.ndarray
    locked: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS, bool))
    contacts: tuple = ()
    passes: tuple = ()
    n_solves: int = 0
    n_steps: int = 0
    # pinocchio (q, v) of this state and the (q, qd) they were converted from
    _pin: tuple | None = field(default=None, repr=False, compare=False)

    @classmethod
    def at_rest(cls, q: np.ndarray) -> DynState:
        """A state at pose ``q`` (26,) with zero velocity."""
        q = np.array(q, float)
        if q.shape != (N_DOF,):
            raise ValueError(f"q must have shape (26,), got {q.shape}")
        return cls(q=q, qd=np.zeros(N_DOF))


def solve_constrained(
    Ainv: np.ndarray, v_free: np.ndarray, C: np.ndarray, target: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Velocity of the step under the equality constraints ``C v = target``.

    Solves ``A (v - v_free) = C^T lam``, ``C v = target`` (Lagrange multipliers): the
    constrained velocity closest to the free one in the metric ``A``. With ``C`` the
    unit rows of fixed joints this is exactly the dynamics of the model whose links
    across those joints are merged (Sec. 5 step 4). This is the array form of each
    solve of the compiled limit procedure (:mod:`._kernels`), kept as its reference.

    Parameters
    ----------
    Ainv : ndarray, shape (26, 26)
        Inverse of the step's metric (``(M + dt D)^-1`` in the second-order mode).
    v_free : ndarray, shape (26,)
    C : ndarray, shape (m, 26)
    target : ndarray, shape (m,)

    Returns
    -------
    v : ndarray, shape (26,)
    lam : ndarray, shape (m,)
        Constraint impulses (``A (v - v_free) = C^T lam``).
    """
    if len(target) == 0:
        return v_free, np.zeros(0)
    AiCt = Ainv @ C.T
    S = C @ AiCt
    # Nearly redundant rows (two contacts of the same fingers): a tiny relative ridge.
    S[np.diag_indices_from(S)] *= 1.0 + 1e-9
    lam = np.linalg.solve(S, target - C @ v_free)
    return v_free + AiCt @ lam, lam


@dataclass
class _Built:
    """One shape's pinocchio models and the per-shape constants of a step."""

    hand: PinHand
    data: pin.Data
    arm_model: pin.Model  # armature h D: computeMinverse gives (M + h D)^-1
    arm_data: pin.Data
    damping: np.ndarray  # (26,)
    phal_ids: list  # pinocchio joint ids of the 15 phalanx links
    phal_length: np.ndarray  # (15,) mm
    phal_radius: np.ndarray  # (15,) mm
    phal_support: np.ndarray  # (15, 26) bool
    h: float  # the step the armature is set for


class HandDynamics:
    """Recursive forward dynamics of the hand (Sec. 5), see :mod:`handtrack.dynamics`.

    Parameters
    ----------
    model : HandModel
    shape : ndarray, shape (16, 3), optional
        Part scales (Sec. 6); change later with :meth:`set_shape`.
    config : DynamicsConfig, optional
    """

    _CACHE = 8  # shapes kept built

    def __init__(
        self,
        model: HandModel,
        shape: np.ndarray | None = None,
        config: DynamicsConfig | None = None,
    ):
        self.model = model
        self.config = config or DynamicsConfig()
        self.pairs: ContactPairs = contact_pairs(model)
        self._lo = model.dof_limits[:, 0].copy()
        self._hi = model.dof_limits[:, 1].copy()
        self._cache: dict[bytes, _Built] = {}
        self._b: _Built | None = None
        self.set_shape(default_shape() if shape is None else shape)

    # ------------------------------------------------------------------ model
    def set_shape(self, shape: np.ndarray) -> None:
        """Rebuild masses, inertias and joint placements for ``shape`` (16, 3).

        Built models are cached by shape, so alternating shapes costs nothing.
        """
        shape = np.asarray(shape, float).reshape(N_PARTS, 3)
        key = shape.tobytes()
        if key not in self._cache:
            if len(self._cache) >= self._CACHE:
                self._cache.pop(next(iter(self._cache)))
            self._cache[key] = self._build(shape)
        self._b = self._cache[key]

    def _build(self, shape: np.ndarray) -> _Built:
        cfg = self.config
        hand = build_pin_hand(self.model, shape, cfg.gravity)
        data = hand.model.createData()
        M0 = pin.crba(hand.model, data, pin.neutral(hand.model))
        tau = np.broadcast_to(np.asarray(cfg.damping_time, float), (N_DOF,))
        damping = np.diag(M0) / tau
        arm = pin.Model(hand.model)
        h = cfg.dt / cfg.substeps
        arm.armature = damping * h  # (M + h D) in one O(n) inverse; see _set_step
        phal = self.pairs.phalanx_links
        return _Built(
            hand=hand,
            data=data,
            arm_model=arm,
            arm_data=arm.createData(),
            damping=damping,
            phal_ids=[int(link) + 1 for link in phal],
            phal_length=hand.dims[phal, 1].copy(),
            phal_radius=capsule_radii(hand.dims[phal]),
            phal_support=hand.support[phal].copy(),
            h=h,
        )

    @property
    def shape(self) -> np.ndarray:
        """Current shape, (16, 3)."""
        return self._b.hand.shape

    @property
    def pin_hand(self) -> PinHand:
        """The pinocchio model at the current shape."""
        return self._b.hand

    @property
    def damping(self) -> np.ndarray:
        """Diagonal damping ``D`` (26,) in pinocchio's velocity coordinates."""
        return self._b.damping

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Mass matrix in our coordinates, ``G^T M_pin G`` (26, 26), at pose ``q``."""
        b = self._b
        M = pin.crba(b.hand.model, b.data, pose_to_pin(q))
        G = velocity_map(q)
        return G.T @ M @ G

    def kinetic_energy(self, state: DynState) -> float:
        """Kinetic energy of ``state``, kg mm^2 / s^2 (= nJ)."""
        qp, v = self._pin_state(state)
        M = pin.crba(self._b.hand.model, self._b.data, qp)
        return 0.5 * float(v @ M @ v)

    def generalized_force(self, q: np.ndarray, wrench) -> np.ndarray:
        """Generalized force ``f_q`` (26,) on our coordinates of per-link wrenches.

        Parameters
        ----------
        q : ndarray, shape (26,)
        wrench : LinkWrench
            World frame (``F``, ``tau`` about ``origin``), e.g.
            :class:`handtrack.cues.forces.SegmentWrenches` with the camera as world.
        """
        b = self._b
        qp = pose_to_pin(q)
        pin.computeJointJacobians(b.hand.model, b.data, qp)
        return force_from_pin(q, self._wrench_tau(b, b.data.J, wrench))

    # ------------------------------------------------------------------ stepping
    def predict(self, state: DynState) -> DynState:
        """The state one frame ahead with no cue force (before any cue is read).

        Second-order mode: the velocity carries the hand on (decayed by damping, kept
        inside the limits and out of contact). First-order mode: the pose stays.
        """
        return self.step(state)

    def step(self, state: DynState, f_q: np.ndarray | None = None, wrench=None) -> DynState:
        """Advance ``state`` by one frame ``dt`` under the given forces.

        Parameters
        ----------
        state : DynState
        f_q : ndarray, shape (26,), optional
            Generalized force on our coordinates (Sec. 3.3, ``f_q = (J_p J)^T f_2d``).
            Held fixed in our coordinates over the frame's substeps.
        wrench : LinkWrench, optional
            Per-link force and torque (Sec. 3.3), world frame; fixed in the world over
            the frame's substeps.

        Returns
        -------
        DynState
            At ``t + dt``; joint angles never leave their limits.
        """
        cfg = self.config
        b = self._b
        if f_q is not None:
            f_q = np.asarray(f_q, float)
            if f_q.shape != (N_DOF,):
                raise ValueError(f"f_q must have shape (26,), got {f_q.shape}")
        if wrench is not None:
            for name in ("F", "tau", "origin"):
                if np.shape(getattr(wrench, name)) != (N_LINKS, 3):
                    raise ValueError(f"wrench.{name} must have shape (21, 3)")
        qp, v = self._pin_state(state)
        r = np.array(state.q, float)[3:6]  # the rotation vector of qp, kept continuous
        n_sub = cfg.substeps
        free = self._free(b, qp, v, self._set_step(b, cfg.dt / n_sub), r, f_q, wrench)
        if np.isfinite(cfg.max_step_angle):
            # the fastest turn over the frame, from the velocity now and after one step
            turn = cfg.dt * max(_max_turn(v), _max_turn(free[2]))
            need = min(_MAX_SUBSTEPS, int(np.ceil(turn / cfg.max_step_angle)))
            if need > n_sub:
                n_sub = need
                free = self._free(b, qp, v, self._set_step(b, cfg.dt / n_sub), r, f_q, wrench)
        h = cfg.dt / n_sub
        n_total = 0
        for i in range(n_sub):
            if i:
                free = self._free(b, qp, v, h, r, f_q, wrench)
            qp, v, r, info = self._advance(b, qp, h, r, *free)
            n_total += info[3]
        q = np.concatenate([qp[:3], r, qp[7:]])
        qd = velocity_from_pin(q, v)
        locked, contacts, passes, _ = info
        return DynState(
            q, qd, locked, contacts, passes, n_total, n_sub, _pin=(qp, v, q.copy(), qd.copy())
        )

    def implicit_step(
        self,
        state: DynState,
        q_lin: np.ndarray,
        H: np.ndarray,
        g: np.ndarray,
    ) -> DynState:
        """One frame under image forces that are springs, integrated implicitly.

        The cue rows of a frame are linear in the pose near ``q_lin``: their generalized
        force is ``f(q) = g - H (q - q_lin)`` with ``g = (J_p J)^T W r`` (Sec. 3.3) and the
        stiffness ``H = (J_p J)^T W (J_p J)``. Implicit Euler of the dynamics with this
        force (pinocchio velocity ``v = G q_dot``, ``tau = G^-T f``),

            (M + h D + h^2 K) v+ = M v + h (tau - b),
            tau = G^-T (g + H (q_lin - q)),  K = G^-T H G^-1,

        (``b`` the bias forces of RNEA, ``q`` the pose at time t) stays stable however stiff
        the image makes the springs, and tends to the Gauss-Newton step of the cues where
        they dominate; the inertia pulls toward the motion the velocity predicts and the
        damping toward rest, which is what holds the DOF the image does not see. The first-
        order law of Eq. (10) becomes ``(W + h K) v = tau``. The joint-limit procedure of
        Sec. 5 and the finger contacts then act on this step in its own metric, as in
        :meth:`step`. Call it again from the same ``state`` with a new ``q_lin`` to iterate
        within a frame.

        Parameters
        ----------
        state : DynState
            The state at the start of the frame (time t).
        q_lin : ndarray, shape (26,)
            Pose the rows were linearised at.
        H : ndarray, shape (26, 26)
            Stiffness of the cue rows in our coordinates (times ``force_gain``).
        g : ndarray, shape (26,)
            Generalized force of the cue rows at ``q_lin`` (times ``force_gain``).

        Returns
        -------
        DynState
            At ``t + dt`` (one integration step; joint angles within their limits).
        """
        cfg = self.config
        b = self._b
        qp, v = self._pin_state(state)
        q0 = np.asarray(state.q, float)
        r = q0[3:6]
        h = self._set_step(b, cfg.dt)
        Gi = np.linalg.inv(velocity_map(q0))  # q_dot = G^-1 v
        K = cfg.force_gain * (Gi.T @ H @ Gi)
        tau = cfg.force_gain * (Gi.T @ (g + H @ (np.asarray(q_lin, float) - q0)))
        pm, data = b.hand.model, b.data
        pin.computeJointJacobians(pm, data, qp)
        J = data.J.copy()
        if cfg.mode == "second":
            M = pin.crba(pm, data, qp)
            M = np.triu(M) + np.triu(M, 1).T
            nle = pin.nonLinearEffects(pm, data, qp, v)
            Ainv = np.linalg.inv(M + h * np.diag(b.damping) + h * h * K)
            base = M @ v - h * nle
        else:
            W = np.linalg.inv(self._first_order_inverse(b, qp, r))
            Ainv = np.linalg.inv(W + h * K)
            base = np.zeros(N_DOF)
        h_tau = h if cfg.mode == "second" else 1.0
        # The spring is linear in our coordinates, but q+ = q (+) h v+ is pinocchio's
        # Lie-group integration, not q + h G^-1 v+: a second pass feeds the difference
        # back into the force so that the step is consistent on the manifold.
        qlin_step = np.asarray(q_lin, float) - q0
        for _ in range(2):
            v_free = Ainv @ (base + h_tau * tau)
            qp_new, v_new, r_new, info = self._advance(b, qp, h, r, J, Ainv, v_free)
            q_new = np.concatenate([qp_new[:3], r_new, qp_new[7:]])
            miss = (q_new - q0) - h * (Gi @ v_new)
            tau = cfg.force_gain * (Gi.T @ (g + H @ (qlin_step - miss)))
        qp, v, r = qp_new, v_new, r_new
        q = np.concatenate([qp[:3], r, qp[7:]])
        qd = velocity_from_pin(q, v)
        locked, contacts, passes, n = info
        return DynState(q, qd, locked, contacts, passes, n, 1, _pin=(qp, v, q.copy(), qd.copy()))

    # ------------------------------------------------------------------ internals
    def _pin_state(self, state: DynState):
        c = state._pin
        if c is not None and np.array_equal(c[2], state.q) and np.array_equal(c[3], state.qd):
            return c[0], c[1]
        q = np.asarray(state.q, float)
        qd = np.asarray(state.qd, float)
        if q.shape != (N_DOF,) or qd.shape != (N_DOF,):
            raise ValueError("state.q and state.qd must have shape (26,)")
        return pose_to_pin(q), velocity_to_pin(q, qd)

    @staticmethod
    def _wrench_tau(b: _Built, J: np.ndarray, wrench) -> np.ndarray:
        F = np.asarray(wrench.F, float)
        o = np.asarray(wrench.origin, float)
        W = np.empty((N_LINKS, 6))  # world spatial force [F, tau_O] about the world origin
        W[:, :3] = F
        W[:, 3:] = wrench.tau
        W[:, 3:] += o[:, _C1] * F[:, _C2] - o[:, _C2] * F[:, _C1]  # + origin x F
        return ((W @ J) * b.hand.support).sum(0)  # sum_l J_l^T W_l

    @staticmethod
    def _set_step(b: _Built, h: float) -> float:
        if h != b.h:  # the armature h D of (M + h D)
            b.arm_model.armature = b.damping * h
            b.h = h
        return h

    def _free(self, b: _Built, qp, v, h, r, f_q, wrench):
        """The unconstrained step: ``(J, Ainv, v_free)`` (Jacobian, metric, velocity)."""
        cfg = self.config
        pm, data = b.hand.model, b.data
        pin.computeJointJacobians(pm, data, qp)  # also the forward kinematics
        J = data.J.copy()

        tau = np.zeros(N_DOF)
        if f_q is not None:  # tau = G^-T f_q
            tau[:3] = rotation_from_quat(qp[3:7]).T @ f_q[:3]
            tau[3:6] = left_jacobian_inverse(r) @ f_q[3:6]
            tau[N_GLOBAL:] = f_q[N_GLOBAL:]
        if wrench is not None:
            tau += self._wrench_tau(b, J, wrench)
        if cfg.force_gain != 1.0:
            tau *= cfg.force_gain

        if cfg.mode == "second":
            # Semi-implicit Euler, damping implicit: (M + h D)(v+ - v) = h (tau - b - D v)
            nle = pin.nonLinearEffects(pm, data, qp, v)
            Ainv = pin.computeMinverse(b.arm_model, b.arm_data, qp)
            v_free = v + h * (Ainv @ (tau - nle - b.damping * v))
        else:
            Ainv = self._first_order_inverse(b, qp, r)
            v_free = Ainv @ tau  # Eq. (10): W q_dot = f_q
        return J, Ainv, v_free

    def _advance(self, b: _Built, qp, h, r, J, Ainv, v_free):
        """Limits and contacts on the free step, then ``q+ = q (+) h v+``."""
        v_new, info = self._constrained(b, b.data, J, qp[7:], v_free, Ainv, h)
        qp_new = pin.integrate(b.hand.model, qp, v_new * h)
        if self.config.limits:  # fixed joints land on their limit up to round-off: exact
            np.clip(qp_new[7:], self._lo, self._hi, out=qp_new[7:])
        return qp_new, v_new, rotvec_from_quat(qp_new[3:7], near=r), info

    def _first_order_inverse(self, b: _Built, qp, r) -> np.ndarray:
        cfg = self.config
        if cfg.metric == "damping":
            return np.diag(1.0 / b.damping)
        if cfg.metric == "mass":
            s = np.sqrt(np.broadcast_to(np.asarray(cfg.damping_time, float), (N_DOF,)))
            Minv = pin.computeMinverse(b.hand.model, b.data, qp)
            return s[:, None] * Minv * s[None, :]
        # identity: q_dot = f_q  ->  v = G G^T tau, G G^T = diag(I, J_l^T J_l, I)
        out = np.eye(N_DOF)
        Jl = left_jacobian_fast(r)
        out[3:6, 3:6] = Jl.T @ Jl
        return out

    def _constrained(self, b: _Built, data, J, qj, v_free, Ainv, h):
        """Sec. 5 steps 2-5 on one integration step; returns v and the step's record."""
        cfg = self.config
        Ainv = np.ascontiguousarray(Ainv)
        flags = (cfg.limit_tol, cfg.contact_tol, cfg.limits, cfg.release, cfg.max_solves)
        if not cfg.contacts:
            v, locked, _, _, _, passes, n_passes, n_solves = _kernels.limit_procedure(
                qj, v_free, Ainv, h, self._lo, self._hi, _NO_GAP, _NO_ROWS, *flags
            )
            contacts = ()
        else:
            oMi = data.oMi
            frames = np.array([oMi[i].homogeneous for i in b.phal_ids])
            pairs = self.pairs
            (v, locked, active, _, lam_c, passes, n_passes, n_solves,
             gap, normal, ca, cb) = _kernels.contact_limit_procedure(
                frames, b.phal_length, b.phal_radius, J, b.phal_support,
                pairs.index_a, pairs.index_b, qj, v_free, Ainv, h, self._lo, self._hi, *flags,
            )  # fmt: skip
            contacts = ()
            if active.any():
                # lam is an impulse in the second-order mode, a force in the first-order one
                imp = 1.0 if cfg.mode == "second" else h
                contacts = tuple(
                    Contact(
                        link_a=int(pairs.link_a[k]),
                        link_b=int(pairs.link_b[k]),
                        normal=normal[k].copy(),
                        point_a=ca[k].copy(),
                        point_b=cb[k].copy(),
                        gap=float(gap[k]),
                        impulse=float(lam_c[k] * imp),
                    )
                    for k in np.flatnonzero(active)
                )
        marks = tuple(tuple(int(j) for j in row if j >= 0) for row in passes[:n_passes])
        return v, (locked, contacts, marks, int(n_solves))


_MAX_SUBSTEPS = 16


def _max_turn(v: np.ndarray) -> float:
    """Fastest rate of turn in a pinocchio velocity: a joint or the palm, rad/s."""
    return max(float(np.abs(v[N_GLOBAL:]).max()), float(np.linalg.norm(v[3:6])))


_C1, _C2 = [1, 2, 0], [2, 0, 1]  # (a x b) = a[C1] b[C2] - a[C2] b[C1]
_NO_GAP = np.zeros(0)
_NO_ROWS = np.zeros((0, N_DOF))
