"""QP whole-body inverse dynamics (Pinocchio for the model, a QP backend for the solve).

Decision variables x = [qdd (nv), f (12)], f the world-frame contact force of each foot.

Equalities:   floating-base rows of  M qdd + h = Jcᵀ f        (6)
              stance foot i:  J_i qdd + J̇_i v = 0              (3 per stance foot)
              swing foot i:   f_i = 0                          (3 per swing foot)
Inequalities: torque limits  -τmax ≤ M_j qdd + h_j − J_jᵀ f ≤ τmax   (12)
              friction pyramid |f_x|, |f_y| ≤ μ f_z and fz_min ≤ f_z ≤ fz_max per foot (5 each)
Cost:         COM acceleration, base angular acceleration, swing-foot acceleration (PD on the
              references), contact forces close to the MPC forces, joint posture, regularisation.

The problem always has the same dimensions (swing feet have f_i = 0 as equalities), so the
backend's workspace is reused and warm started from tick to tick.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from controllers.hotqp import HOT_BACKENDS, NATIVE_DAQP, DaqpHot, make_hot
from controllers.qp import QPProblem, make_backend
from controllers.wbc_kernel import J0, NV, assemble, task_gradient
from sim import native
from sim.robot import PinRobot

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class WBCConfig:
    """Whole-body controller weights and gains."""

    backend: str = "daqp"
    """QP backend name: "daqp" or "proxsuite" (hot-path workspaces, controllers.hotqp), or any
    controllers.qp backend ("osqp", "casadi", "qpsolvers:<name>"). DAQP is the default because
    it solves this 30-variable QP in less than half ProxSuite's time (bench.perf shows both)."""
    native: bool = True
    """Set the QP up in one compiled call (sim.native: Pinocchio's terms, the
    products and the assembly, bit for bit the Python path) when it is built; False, or
    not built: the Python path."""
    mu: float = 0.5
    """Friction coefficient of the pyramid (the simulator's is 0.8)."""
    fz_min: float = 0.0
    """Minimum normal force of a stance foot [N]."""
    fz_max: float = 150.0
    """Maximum normal force of a stance foot [N]."""
    w_com: float = 1.0
    w_ori: float = 1.0
    w_swing: float = 10.0
    w_force: float = 1e-3
    """Weight of ‖f − f_mpc‖² [1/N²]."""
    w_posture: float = 1e-4
    w_reg: float = 1e-6
    kp_com: tuple[float, float, float] = (60.0, 60.0, 100.0)
    kd_com: tuple[float, float, float] = (12.0, 12.0, 20.0)
    kp_ori: tuple[float, float, float] = (150.0, 150.0, 60.0)
    kd_ori: tuple[float, float, float] = (20.0, 20.0, 12.0)
    kp_swing: float = 1500.0
    """Swing-foot acceleration PD stiffness [1/s²]."""
    kd_swing: float = 70.0
    kp_posture: float = 50.0
    kd_posture: float = 5.0


@dataclass(frozen=True, slots=True)
class LegPosture:
    """A joint-space target for one leg (fault mode: a lifted leg with a limp joint)."""

    leg: int
    """Canonical leg index."""
    q: tuple[float, float, float]
    """Hip, thigh, calf targets [rad]."""
    weight: tuple[float, float, float]
    """Task weight per joint (0: the joint is left to its dynamics)."""
    kp: float = 100.0
    """Stiffness [1/s²]."""
    kd: float = 20.0
    """Damping [1/s]."""


@dataclass(frozen=True, slots=True)
class WBCReference:
    """What the WBC tracks this tick (world frame, canonical leg order)."""

    com_pos: np.ndarray
    com_vel: np.ndarray
    com_acc: np.ndarray
    R: np.ndarray
    """Desired base orientation (body -> world)."""
    omega: np.ndarray
    """Desired base angular velocity, world [rad/s]."""
    ang_acc: np.ndarray
    """Feed-forward base angular acceleration, world [rad/s^2]."""
    stance: np.ndarray
    """(4,) bool: feet constrained to stay put."""
    forces: np.ndarray
    """(4, 3) contact forces from the MPC [N]."""
    foot_pos: np.ndarray
    foot_vel: np.ndarray
    foot_acc: np.ndarray
    """(4, 3) swing references (ignored for stance feet)."""


@dataclass(frozen=True, slots=True)
class WBCOutput:
    """Result of one WBC tick."""

    tau: np.ndarray
    """Joint torques (12, canonical order) [N m]; NaN when the QP failed."""
    qdd: np.ndarray
    forces: np.ndarray
    """(4, 3) contact forces of the solution [N]."""
    status: str
    """QP status (controllers.qp.QPStatus)."""
    solve_time_s: float
    iterations: int
    problem: QPProblem | None
    """The QP, kept when it failed (or always with keep_problem=True), for inspection."""

    @property
    def ok(self) -> bool:
        return self.status == "solved"


class WholeBodyController:
    """Weighted QP inverse dynamics over the Pinocchio model of `robot`."""

    def __init__(self, robot: PinRobot, cfg: WBCConfig = WBCConfig()) -> None:
        self.robot = robot
        self.cfg = cfg
        self.model = robot.model
        self.data = robot.model.createData()
        nv = self.model.nv
        if cfg.backend in HOT_BACKENDS:
            self._hot = make_hot(cfg.backend, nv + 12, 18, 32)
            self.backend = None
        else:
            self._hot = None
            self.backend = make_backend(cfg.backend)
        self.keep_problem = False
        self.nv = nv
        self.n = nv + 12
        self._a0 = np.zeros(nv)
        jv = np.asarray(robot.v_idx)
        # A contiguous index range becomes a slice: views instead of fancy-index copies.
        contiguous = bool(np.all(np.diff(jv) == 1))
        self._jv = slice(int(jv[0]), int(jv[-1]) + 1) if contiguous else jv
        qi = np.asarray(robot.q_idx)
        self._jq = slice(int(qi[0]), int(qi[-1]) + 1) if np.all(np.diff(qi) == 1) else qi
        self._tau_max = robot.torque_limits()
        self._q_nom = np.tile(robot.desc.stand_q, 4)
        self._damping = robot.desc.damping
        mu = cfg.mu
        # Friction rows of one foot: [fx fy fz] -> 4 pyramid rows + 1 normal row.
        fr = np.array(
            [[1, 0, -mu], [-1, 0, -mu], [0, 1, -mu], [0, -1, -mu], [0, 0, 1]], dtype=float
        )
        if isinstance(self._hot, DaqpHot):  # rows written straight into the solver's matrix
            self._A, self._C = self._hot.stacked()
        else:
            self._A, self._C = np.zeros((6 + 12, self.n)), np.zeros((12 + 20, self.n))
        for i in range(4):
            self._C[12 + 5 * i : 17 + 5 * i, nv + 3 * i : nv + 3 * i + 3] = fr
        self._l = np.full(32, -1e20)
        self._u = np.zeros(32)
        self._b = np.zeros(18)
        # Tasks on q̈ (rows: COM 3, base orientation 3, feet 12); the force and posture tasks
        # have constant (identity) Jacobians, so their Hessian part is precomputed.
        self._Jt = np.zeros((18, nv))
        self._rt = np.zeros(18)
        self._wt = np.zeros(18)
        self._wt[0:3] = cfg.w_com
        self._wt[3:6] = cfg.w_ori
        self._H_const = cfg.w_reg * np.eye(self.n)
        self._H_const[nv:, nv:] += cfg.w_force * np.eye(12)
        self._H_const[self._jv, self._jv] += cfg.w_posture * np.eye(12)
        self._g = np.zeros(self.n)
        self._kp_com = np.asarray(cfg.kp_com)
        self._kd_com = np.asarray(cfg.kd_com)
        self._kp_ori = np.asarray(cfg.kp_ori)
        self._kd_ori = np.asarray(cfg.kd_ori)
        # The foot Jacobians are written straight into the task rows they fill.
        self._Jc = self._Jt[6:18]
        self._Jc3 = self._Jc.reshape(4, 3, nv)
        self._dJv = np.zeros(12)
        self._dJv3 = self._dJv.reshape(4, 3)
        self._patterns: dict[bytes, tuple[np.ndarray, ...]] = {}
        self._pattern_key: bytes | None = None
        # Persistent buffers of the per-tick products (same arithmetic, no allocations).
        self._H = self._H_const.copy()
        self._Hc_qq = self._H_const[0:nv, 0:nv].copy()
        self._Jw = np.zeros((18, nv))
        self._JtJw = np.zeros((nv, nv))
        self._neg_tau_max = -self._tau_max
        self._feet = tuple(enumerate(robot.foot_frames))
        self._mass = float(sum(inertia.mass for inertia in self.model.inertias))
        self._tau_max_nominal = self._tau_max.copy()
        self._override: LegPosture | None = None
        # Packed inputs of the compiled assembly (controllers.wbc_kernel.assemble).
        self._rows = np.ones(12)
        self._hj = np.zeros(12)
        self._damping12 = np.full(12, float(self._damping))
        self._gains = np.array(
            [
                cfg.kp_com,
                cfg.kd_com,
                cfg.kp_ori,
                cfg.kd_ori,
                (cfg.kp_swing, cfg.kd_swing, cfg.w_force),
                (cfg.w_posture, cfg.kp_posture, cfg.kd_posture),
            ],
            dtype=float,
        )
        if nv != NV or self._jv != slice(J0, J0 + 12) or self._jq != slice(7, 19):
            raise ValueError(f"WBC kernel expects nv={NV} with joints at {J0}:{J0 + 12}")
        self._native_solve = False
        self._front = self._native_front() if cfg.native else None

    @property
    def native_tick(self):
        """The compiled nominal tick of the WBC (sim.native's `Front.tick`: swing references,
        compute, clamped torques) when the set-up and the solve are compiled and no leg
        posture overrides a foot task; else None."""
        if self._front is None or not self._native_solve or self._override is not None:
            return None
        return self._front.tick

    @property
    def engine(self) -> str:
        """ "native" (the compiled set-up) or "python"."""
        return "python" if self._front is None else "native"

    def _native_front(self):
        """The compiled set-up bound to this controller's buffers, with the compiled DAQP
        solve when DAQP is the backend (None: not built)."""
        module = native.module()
        if module is None:
            return None
        front = module.Front(
            self.model, self.data, list(self.robot.foot_frames),
            self._Jt, self._dJv, self._A, self._b, self._C, self._l, self._u, self._hj,
            self._rt, self._Jw, self._g, self._H, self._Hc_qq, self._JtJw, self._wt,
            self._damping12, self._gains, self._q_nom,
        )  # fmt: skip
        front.set_pattern_config(self.cfg.fz_min, self.cfg.fz_max, self.cfg.w_swing)
        hot = self._hot
        daqp = hot if isinstance(hot, DaqpHot) and hot.version() == NATIVE_DAQP else None
        self._native_solve = daqp is not None
        if daqp is not None:
            stacked, bu, bl, sense = daqp.buffers()
            front.bind_daqp(daqp.library(), stacked, bu, bl, sense, daqp.settings(), daqp.tol)
        return front

    # -- fault mode (never called in a fault-free trial) -------------------------------------
    def set_capacity(self, capacity: np.ndarray, limp_band: float = 0.05) -> None:
        """Torque limits scaled by `capacity` (12,): 1 healthy, 0 an unactuated joint, whose
        torque row is then held within ±`limp_band` [N m] (a band, not an equality: the
        dynamics of the limp joint stay in the QP as a constraint on q̈ and f)."""
        cap = np.clip(np.asarray(capacity, dtype=float), 0.0, 1.0)
        self._tau_max = np.maximum(self._tau_max_nominal * cap, limp_band)
        self._neg_tau_max = -self._tau_max

    def set_leg_posture(self, posture: LegPosture | None) -> None:
        """Drive one leg by a joint-space PD instead of its foot task (None: back to normal)."""
        self._override = posture
        self._pattern_key = None  # the task weights are rewritten on the next compute
        if self._front is not None:
            self._front.reset_pattern()

    def _stance_pattern(self, stance: np.ndarray) -> tuple[np.ndarray, ...]:
        """Cached per stance mask: row mask (12,), swing force-identity block, lower / upper
        bounds of the 20 friction rows, swing task weights.

        A swing foot's force is fixed to 0 by its equality rows; its friction-pyramid and
        normal-force rows are then implied, and kept at ±1e20 (inactive): as active rows they
        are linearly dependent on the equalities, which quadprog's Goldfarb-Idnani method
        reports as "constraints are inconsistent" (311 of 600 replayed trot QPs failed so).
        DAQP's solution is the same either way."""
        key = stance.tobytes()
        pat = self._patterns.get(key)
        if pat is None:
            rows = np.repeat(stance.astype(float), 3)
            swing_eye = np.diag(1.0 - rows)
            lo = np.full(20, -1e20)
            hi = np.zeros(20)
            for i in range(4):
                if stance[i]:
                    lo[5 * i + 4], hi[5 * i + 4] = self.cfg.fz_min, self.cfg.fz_max
                else:
                    hi[5 * i : 5 * i + 5] = 1e20
            w_sw = np.where(rows > 0, 0.0, self.cfg.w_swing)
            pat = (rows, swing_eye, np.concatenate([lo, hi]), w_sw)
            self._patterns[key] = pat
        return pat

    def compute(
        self,
        q: np.ndarray,
        v: np.ndarray,
        ref: WBCReference,
        foot_pos: np.ndarray,
        R: np.ndarray,
    ) -> WBCOutput:
        """Torques for Pinocchio state (q, v) tracking `ref`.

        foot_pos: (4, 3) measured foot positions, world [m]; R: base rotation (body -> world).
        """
        m, d, nv = self.model, self.data, self.nv
        front = self._front
        if front is None:
            pin.computeAllTerms(m, d, q, v)
            pin.centerOfMass(m, d, q, v, self._a0)
            Jc3, dJv3 = self._Jc3, self._dJv3
            for i, fid in self._feet:
                Jc3[i] = pin.getFrameJacobian(m, d, fid, _LWA)[0:3]
                dJv3[i] = pin.getFrameClassicalAcceleration(m, d, fid, _LWA).linear
        else:
            front.terms(q, v)
        A, b, C, lo, up = self._A, self._b, self._C, self._l, self._u
        Jt, wt, H, g = self._Jt, self._wt, self._H, self._g
        if front is not None:
            front.pattern(ref.stance)
        elif (key := ref.stance.tobytes()) != self._pattern_key:
            self._pattern_key = key
            self._rows, swing_eye, fz_bounds, w_sw = self._stance_pattern(ref.stance)
            A[6:, nv:] = swing_eye
            lo[12:32] = fz_bounds[0:20]
            up[12:32] = fz_bounds[20:40]
            wt[6:18] = w_sw
        ov = self._override
        if ov is not None:
            wt[6 + 3 * ov.leg : 9 + 3 * ov.leg] = 0.0
        if front is not None:
            front.assemble(
                v, q, self._tau_max, ref.R, R, ref.com_acc, ref.com_pos,
                ref.com_vel, ref.ang_acc, ref.omega, ref.foot_acc, ref.foot_pos, foot_pos,
                ref.foot_vel, ref.forces,
            )  # fmt: skip
        else:
            self._assemble(q, v, ref, foot_pos, R)
        if ov is not None:
            self._add_leg_posture(ov, q, v, H, g)
        problem = None
        if front is not None and self._native_solve:
            x, status, iters, solve_time, tau = front.solve()
            if status != "solved" or self.keep_problem:
                problem = self._problem(H, g)
            return WBCOutput(
                tau=np.full(12, np.nan) if tau is None else tau,
                qdd=x[0:nv],
                forces=x[nv:].reshape(4, 3),
                status=status,
                solve_time_s=solve_time,
                iterations=iters,
                problem=problem,
            )
        t0 = time.perf_counter()
        if self._hot is not None:
            x, status = self._hot.solve(H, g, A, b, C, lo, up)
            iters = self._hot.iterations
        else:
            problem = self._problem(H, g)
            result = self.backend.solve(problem)
            x, status, iters = result.x, result.status, result.iterations
        solve_time = time.perf_counter() - t0
        if status != "solved" or self.keep_problem:
            problem = problem or self._problem(H, g)
        qdd, f = x[0:nv], x[nv:]
        if status == "solved":
            tau = d.M[self._jv] @ qdd + self._hj - Jt[6:18, self._jv].T @ f
        else:
            tau = np.full(12, np.nan)
        return WBCOutput(
            tau=tau,
            qdd=qdd,
            forces=f.reshape(4, 3),
            status=status,
            solve_time_s=solve_time,
            iterations=iters,
            problem=problem,
        )

    def _assemble(
        self, q: np.ndarray, v: np.ndarray, ref: WBCReference, foot_pos: np.ndarray, R: np.ndarray
    ) -> None:
        """The QP's set-up after Pinocchio's terms, in Python (what the compiled front does)."""
        d, nv, Jt, Jw, rt = self.data, self.nv, self._Jt, self._Jw, self._rt
        Jt[0:3] = d.Jcom
        Jt[3:6, 3:6] = R
        assemble(
            d.M, d.nle, Jt, self._dJv, self._rows, self._damping12, v, self._tau_max, self._wt,
            self._gains, ref.R.dot(R.T), R.dot(v[3:6]), self._Jc.dot(v),
            ref.com_acc, ref.com_pos, ref.com_vel, d.com[0], d.vcom[0], d.acom[0], ref.ang_acc,
            ref.omega, ref.foot_acc, ref.foot_pos, foot_pos, ref.foot_vel, ref.forces,
            self._A, self._b, self._C, self._l, self._u, self._hj, rt, Jw, self._g,
        )  # fmt: skip
        np.add(self._Hc_qq, np.dot(Jt.T, Jw, out=self._JtJw), out=self._H[0:nv, 0:nv])
        task_gradient(self._g, Jw.T.dot(rt), v, q[self._jq], self._q_nom, self._gains)

    def _add_leg_posture(
        self, ov: LegPosture, q: np.ndarray, v: np.ndarray, H: np.ndarray, g: np.ndarray
    ) -> None:
        """Cost w ‖q̈_leg − (kp (q_t − q) − kd q̇)‖² on the leg's joints with weight > 0."""
        iv = np.asarray(self.robot.v_idx[3 * ov.leg : 3 * ov.leg + 3])
        iq = np.asarray(self.robot.q_idx[3 * ov.leg : 3 * ov.leg + 3])
        w = np.asarray(ov.weight, dtype=float)
        acc = ov.kp * (np.asarray(ov.q) - q[iq]) - ov.kd * v[iv]
        H[iv, iv] += w
        g[iv] -= w * acc

    def joint_terms(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint rows of M (12, nv), joint bias + damping torques (12,) [N m] and the stacked
        foot Jacobians (12, nv) of the last `compute` (views; copy to keep), at velocity `v`
        (the one passed to `compute`)."""
        d, jv = self.data, self._jv
        return d.M[jv], d.nle[jv] + self._damping * v[jv], self._Jc

    def _problem(self, H: np.ndarray, g: np.ndarray) -> QPProblem:
        """The current QP as a standalone problem (arrays copied)."""
        return QPProblem(
            H=H.copy(),
            g=g.copy(),
            A=self._A.copy(),
            b=self._b.copy(),
            C=self._C.copy(),
            l=self._l.copy(),
            u=self._u.copy(),
        )
