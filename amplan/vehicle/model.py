"""The vehicle as a Pinocchio model (free-flyer base + arm) with the quantities the planner needs.

Pinocchio conventions used here: q = [p_eb (world), quat (x, y, z, w), η]; v = [v_b (base linear
velocity in B), ω_b, η̇]; a = d/dt v (derivative of the local twist, not the classical
acceleration). The base joint frame is B (FLU), its origin the base's geometric centre.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .types import G, VehicleDescription
from .urdf import link_names


@dataclass(frozen=True, eq=False)
class ArmJets:
    """CoM offset c(η) of the whole vehicle in B and its B-frame time derivatives.

    c, dc, ddc: shape (N, 3), m, m/s, m/s². state: the arm's vdyn.ChainState they were computed
    from (reused by the inverse dynamics), or None.
    """

    c: np.ndarray
    dc: np.ndarray
    ddc: np.ndarray
    state: object = None


_D_COM: dict[str, np.ndarray] = {}


class VehicleModel:
    """Pinocchio model and derived properties of one vehicle description."""

    def __init__(self, desc: VehicleDescription):
        import pinocchio as pin

        self.desc = desc
        self.k = desc.k
        model = pin.Model()
        model.name = desc.name
        model.gravity = pin.Motion(np.array([0.0, 0.0, -G]), np.zeros(3))
        root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
        b = desc.base
        model.appendBodyToJoint(root, pin.Inertia(b.mass, b.com, b.inertia), pin.SE3.Identity())
        model.addBodyFrame("base_link", root, pin.SE3.Identity(), 0)
        parent = root
        self.link_names = link_names(desc)
        for j, lname in zip(desc.joints, self.link_names):
            jm = (pin.JointModelRevoluteUnaligned(*j.axis) if j.kind == "revolute"
                  else pin.JointModelPrismaticUnaligned(*j.axis))
            jid = model.addJoint(parent, jm, pin.SE3(j.origin_R, j.origin_p), j.name,
                                 np.array([j.effort]), np.array([j.velocity]),
                                 np.array([j.lower]), np.array([j.upper]))
            model.appendBodyToJoint(jid, pin.Inertia(j.link.mass, j.link.com, j.link.inertia),
                                    pin.SE3.Identity())
            model.addBodyFrame(lname, jid, pin.SE3.Identity(), len(model.frames) - 1)
            parent = jid
        t = desc.tool
        tool_joint = 1 if t.parent < 0 else t.parent + 2
        model.addFrame(pin.Frame("tool", tool_joint, pin.SE3(t.origin_R, t.origin_p),
                                 pin.FrameType.OP_FRAME))
        self.model = model
        self.data = model.createData()
        self.tool_frame = model.getFrameId("tool")
        self.link_frames = [model.getFrameId(n) for n in self.link_names]
        self.m_t = float(sum(inert.mass for inert in model.inertias))
        self.eta_lower = np.array([j.lower for j in desc.joints])
        self.eta_upper = np.array([j.upper for j in desc.joints])
        # velocity and effort ranges [lo, hi] per joint (lo < 0 < hi; asymmetric where the file
        # says so), and the symmetric magnitude min(−lo, hi) for what needs one number
        self.eta_vel_lo = np.array([j.velocity_range[0] for j in desc.joints])
        self.eta_vel_hi = np.array([j.velocity_range[1] for j in desc.joints])
        self.eta_effort_lo = np.array([j.effort_range[0] for j in desc.joints])
        self.eta_effort_hi = np.array([j.effort_range[1] for j in desc.joints])
        self.eta_vel = np.minimum(-self.eta_vel_lo, self.eta_vel_hi)
        self.eta_effort = np.minimum(-self.eta_effort_lo, self.eta_effort_hi)

    # ------------------------------------------------------------------ configuration helpers
    def q_body(self, eta: np.ndarray) -> np.ndarray:
        """Configuration with the base at the origin, level (B = E): [0, 0, 0, 0, 0, 0, 1, η]."""
        q = np.zeros(7 + self.k)
        q[6] = 1.0
        q[7:] = eta
        return q

    @cached_property
    def geometry(self):
        """The vehicle's solids for the corridor check (amplan.vehicle.geometry.Geometry)."""
        from .geometry import vehicle_geometry

        return vehicle_geometry(self.desc)

    @cached_property
    def enclosing_radius(self) -> float:
        """A ball around the base origin holding the vehicle in any pose (vehicle.geometry)."""
        from .geometry import enclosing_radius

        return enclosing_radius(self.geometry, self.desc)

    @cached_property
    def vdyn(self):
        """The vectorized kinematics/dynamics of this vehicle (amplan.vehicle.vdyn.VDyn)."""
        from .vdyn import VDyn

        return VDyn(self.desc)

    def arm_jets(self, eta: np.ndarray, deta: np.ndarray, ddeta: np.ndarray,
                 backend: str = "vdyn") -> ArmJets:
        """c(η), ċ, c̈ in B for N samples. eta, deta, ddeta: shape (N, k).

        backend "vdyn": vectorized over the samples (amplan.vehicle.vdyn); "pinocchio": Pinocchio's
        centerOfMass, one call per sample (the reference implementation).
        """
        if backend == "vdyn":
            st = self.vdyn.chain(np.asarray(eta, dtype=float).T, np.asarray(deta, dtype=float).T,
                                 np.asarray(ddeta, dtype=float).T)
            return ArmJets(st.c.T, st.dc.T, st.ddc.T, st)
        if backend != "pinocchio":
            raise ValueError(f"unknown backend {backend!r}: 'vdyn' or 'pinocchio'")
        import pinocchio as pin

        N = eta.shape[0]
        out = np.empty((N, 3, 3))
        q = np.zeros((N, 7 + self.k))
        q[:, 6] = 1.0
        q[:, 7:] = eta
        v = np.zeros((N, 6 + self.k))
        v[:, 6:] = deta
        a = np.zeros((N, 6 + self.k))
        a[:, 6:] = ddeta
        com, model, data = pin.centerOfMass, self.model, self.data
        for i in range(N):
            com(model, data, q[i], v[i], a[i])
            out[i, 0], out[i, 1], out[i, 2] = data.com[0], data.vcom[0], data.acom[0]
        return ArmJets(out[:, 0], out[:, 1], out[:, 2])

    def com_offset(self, eta: np.ndarray) -> np.ndarray:
        """c(η) in B, shape (3,) for one configuration η of shape (k,)."""
        import pinocchio as pin

        return np.array(pin.centerOfMass(self.model, self.data, self.q_body(eta)))

    def tool_in_body(self, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool pose in B for one η: (R_bt (3, 3), p_bt (3,))."""
        import pinocchio as pin

        pin.framesForwardKinematics(self.model, self.data, self.q_body(eta))
        M = self.data.oMf[self.tool_frame]
        return np.array(M.rotation), np.array(M.translation)

    def frames_in_body(self, eta: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Poses in B of each link frame then the tool: list of (R (3, 3), p (3,))."""
        import pinocchio as pin

        pin.framesForwardKinematics(self.model, self.data, self.q_body(eta))
        ids = self.link_frames + [self.tool_frame]
        return [(np.array(self.data.oMf[f].rotation), np.array(self.data.oMf[f].translation))
                for f in ids]

    def tool_jacobian_body(self, eta: np.ndarray) -> np.ndarray:
        """Tool-frame Jacobian w.r.t. η in B (LOCAL_WORLD_ALIGNED), shape (6, k): [v; ω]."""
        import pinocchio as pin

        q = self.q_body(eta)
        J = pin.computeFrameJacobian(self.model, self.data, q, self.tool_frame,
                                     pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return np.array(J[:, 6:])

    # ------------------------------------------------------------------ rotors
    @cached_property
    def allocation(self) -> np.ndarray:
        """D (4 × 2n): [f_t, τ_x, τ_y, τ_z] = D f. τ about the base origin in B.

        A CCW rotor (seen from above) exerts a CW reaction torque: −(c_m/c_f)·f about z_b.
        """
        cols = []
        for r in self.desc.rotors:
            x, y, _ = r.position
            cols.append([1.0, y, -x, -r.spin * self.desc.moment_ratio])
        return np.array(cols).T

    @cached_property
    def allocation_pinv(self) -> np.ndarray:
        """D⁺ (2n × 4), the minimum-norm allocation f = D⁺ [f_t, τ_b] (without rotor limits)."""
        return self.alloc.pinv

    @cached_property
    def alloc(self):
        """The rotor allocation with its limits (amplan.vehicle.allocation): the exact test of a
        wrench against [0, f_max] for any rotor count, its margin, and the rotor thrusts."""
        from .allocation import allocation

        return allocation(self.allocation, self.f_max)

    @cached_property
    def f_max(self) -> np.ndarray:
        return np.array([r.max_thrust for r in self.desc.rotors])

    @property
    def hover_thrust(self) -> float:
        """Total thrust at hover, m_t g (N)."""
        return self.m_t * G

    @cached_property
    def thrust_bounds_tightened(self) -> tuple[float, float]:
        """Paper Lemma 2: total-thrust interval [f̃_t^min, f̃_t^max] (N) inside which any body
        torque in the box |τ_b| ≤ τ_b^max is realizable with every rotor in [0, f_max].

        Exact for any rotor count (from the facets of the allocation zonotope,
        `Allocation.thrust_interval`); on a quadrotor it is the paper's interval from D⁺ = D⁻¹
        (f_i = a_i f_t + b_iᵀ τ, the worst τ in the box shifting f_i by Σ|b_ij|τ_j). With more
        rotors D⁺ gives only a sub-interval. lo > hi: no total thrust realizes the whole box.
        """
        return self.alloc.thrust_interval(self.desc.body_torque_max)

    @cached_property
    def mass_fingerprint(self) -> str:
        """Digest of everything c(η) depends on (base and link masses, CoMs, joint kinds, axes,
        origins and position limits): equal fingerprints, equal d_com."""
        import hashlib

        h = hashlib.sha256()
        b = self.desc.base
        for x in (b.mass, b.com):
            h.update(np.asarray(x, dtype=float).tobytes())
        for j in self.desc.joints:
            h.update(j.kind.encode())
            for x in (j.axis, j.origin_R, j.origin_p, j.link.mass, j.link.com, j.lower, j.upper):
                h.update(np.asarray(x, dtype=float).tobytes())
        return h.hexdigest()

    @property
    def d_com(self) -> np.ndarray:
        """Max |c(η)| per axis in B over the joint box (paper's d_CoM), m. Shape (3,).

        A pure function of the mass properties and joint limits, cached per process by
        `mass_fingerprint` (planning many missions of one vehicle computes it once)."""
        key = self.mass_fingerprint
        got = _D_COM.get(key)
        if got is None:
            got = _D_COM[key] = self._d_com()
        return got.copy()

    def _d_com(self) -> np.ndarray:
        """Max |c(η)| per axis in B over the joint box (paper's d_CoM), m. Shape (3,).

        Evaluated on the box corners plus a fixed low-discrepancy sample, the best samples of each
        axis refined by a bounded local maximisation (deterministic), plus 2 %.
        """
        if self.k == 0:
            return np.abs(self.com_offset(np.zeros(0)))
        from scipy.stats import qmc

        lo, hi = self.eta_lower, self.eta_upper
        pts = qmc.Sobol(self.k, scramble=False).random_base2(10)
        corners = np.array(np.meshgrid(*[[0.0, 1.0]] * self.k)).reshape(self.k, -1).T
        pts = np.vstack([pts, corners, np.full((1, self.k), 0.5)])
        from scipy.optimize import minimize

        vals = self.vdyn.com(lo + pts * (hi - lo))  # (n, 3), all samples at once
        best = np.abs(vals).max(axis=0)
        # refine the best samples of each axis and sign with a bounded local maximisation
        # (analytic gradient: the CoM Jacobian)
        for ax in range(3):
            for sign in (1.0, -1.0):
                def f(e, ax=ax, sign=sign):
                    c, J = self.vdyn.com_jacobian(e[None, :])
                    return -sign * c[0, ax], -sign * J[0, ax]

                for idx in np.argsort(-sign * vals[:, ax])[:3]:
                    r = minimize(f, lo + pts[idx] * (hi - lo), jac=True, method="L-BFGS-B",
                                 bounds=list(zip(lo, hi)))
                    best[ax] = max(best[ax], abs(self.com_offset(r.x)[ax]))
        return best * 1.02
