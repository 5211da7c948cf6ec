"""Convex MPC of the MIT Cheetah (Di Carlo et al. 2018) with planned footholds as lever arms.

State (13): x = [roll, pitch, yaw, p (3), ω world (3), v world (3), −g]; inputs: the world-frame
ground reaction force of every STANCE foot at every horizon step. Dynamics, linearised about
the reference yaw ψ̄:

    Θ̇ = R_z(ψ̄)ᵀ ω,   ṗ = v,   ω̇ = I_w⁻¹ Σ r_i × f_i,   v̇ = Σ f_i / m + g,
    I_w = R_z I_b R_zᵀ.

Unlike Cheetah-Software, the lever arm of foot i at step k comes from the caller's per-step
foot positions (the PLANNED footholds of future stance phases):
r_i(k) = feet_world[k, i] − p(k), with p(0) the measured COM and p(k) = x_ref[k − 1, 3:6] the
reference COM at the start of step k. ``x_ref[k]`` is the reference of the predicted state
x_{k+1}, as in Cheetah-Software.

Discretisation is zero-order hold. The continuous A is nilpotent (A³ = 0), so
expm(A t) = I + A t + A² t²/2 and ∫₀^dt expm(A s) ds = I dt + A dt²/2 + A² dt³/6 exactly;
the powers A_d^m = expm(A m dt) follow in closed form, with no matrix exponential at run time.

Condensed QP over the stance forces U (swing-leg variables are removed):
X = A_qp x0 + B_qp U,  H = 2 (B_qpᵀ S B_qp + R I),  g = 2 B_qpᵀ S (A_qp x0 − X_ref), with per
stance foot and step |f_x| ≤ μ f_z, |f_y| ≤ μ f_z, f_z,min ≤ f_z ≤ f_z,max (six one-sided rows).
With ``force_reference="gravity"`` (default) the force penalty is R‖U − U_g‖², U_g sharing m·g
over the stance feet of each step, which adds −2 R U_g to g (see MPCConfig.force_reference).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controllers.exceptions import ConfigError, ShapeError
from controllers.qp import QPBackend, QPProblem, QPStatus, check_backend_name, make_backend
from sim import native as sim_native

FloatArray = NDArray[np.float64]

N_STATE = 13
N_LEGS = 4
N_U = 3 * N_LEGS


@dataclass(frozen=True)
class MPCConfig:
    """Convex MPC settings."""

    horizon: int = 10
    """Number of prediction steps N."""
    dt: float = 0.03
    """Prediction step in [s]."""
    Q: tuple[float, ...] = (0.25, 0.25, 10.0, 2.0, 2.0, 50.0, 0.0, 0.0, 0.3, 0.2, 0.2, 0.1)
    """State weights, order roll pitch yaw x y z wx wy wz vx vy vz (Cheetah-Software's)."""
    R: float = 1e-5
    """Force weight in [1/N²]; 4e-5 made the stand slide (REFERENCE §9), 1e-5 did not."""
    mu: float = 0.4
    """Friction coefficient of the linearised pyramid."""
    fz_min: float = 0.0
    """Least normal force of a stance foot in [N]."""
    fz_max: float = 120.0
    """Largest normal force of a stance foot in [N]."""
    gravity: float = 9.81
    """Gravitational acceleration in [m/s²]."""
    force_reference: Literal["zero", "gravity"] = "gravity"
    """What R pulls the forces towards: "zero" is Cheetah-Software's R‖U‖²; "gravity" is
    R‖U − U_g‖² with U_g sharing m·g evenly over the stance feet of each step. With "zero"
    the end of the horizon sheds force and the first step over-pushes (static stand at
    N = 10, R = 1e-5: Σf_z = 1.045 m·g); "gravity" removes that bias."""
    backend: str = "quadprog"
    """QP backend name (controllers.qp.backend_names()). quadprog (direct) and DAQP tie on the
    N = 10 trot (build + solve medians 0.21 / 0.19 ms); quadprog was faster accelerating with
    friction rows active (0.32 / 0.32 ms, solve 0.21 / 0.23) and has no multi-ms outliers
    (one 120-variable stand QP: quadprog 0.42 ms, DAQP 0.97 ms); ProxSuite 0.39, OSQP 0.93,
    CasADi/qpOASES 1.05 ms on the trot."""
    backend_options: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    """Options passed to controllers.qp.make_backend."""
    native: bool = True
    """Build, solve and predict in one compiled call (sim.native's `Mpc`, bit for bit this
    module's arithmetic and the quadprog backend's solve) when the module is built, the
    backend is quadprog (release NATIVE_QUADPROG) without options and horizon >= 2; else
    the Python path."""

    def __post_init__(self) -> None:
        if self.horizon < 1:
            raise ConfigError(f"horizon must be >= 1, got {self.horizon}")
        if not self.dt > 0:
            raise ConfigError(f"dt must be > 0, got {self.dt}")
        if len(self.Q) != 12 or any(not q >= 0 for q in self.Q):
            raise ConfigError(f"Q must hold 12 non-negative weights, got {self.Q}")
        if not self.R > 0:
            raise ConfigError(f"R must be > 0, got {self.R}")
        if not self.mu > 0:
            raise ConfigError(f"mu must be > 0, got {self.mu}")
        if not 0 <= self.fz_min <= self.fz_max:
            raise ConfigError(f"need 0 <= fz_min <= fz_max, got {self.fz_min}, {self.fz_max}")
        if not self.gravity > 0:
            raise ConfigError(f"gravity must be > 0, got {self.gravity}")
        if self.force_reference not in ("zero", "gravity"):
            raise ConfigError(
                f"force_reference must be 'zero' or 'gravity', got {self.force_reference!r}"
            )
        check_backend_name(self.backend)


@dataclass(frozen=True, eq=False)
class MPCSolution:
    """Outcome of one MPC solve.

    forces: World-frame force of each leg (FL, FR, RL, RR order of the inputs) for the first
        step, (4, 3) in [N]; zeros for swing legs and whenever ``ok`` is False.
    forces_horizon: Forces at every step, (N, 4, 3) in [N]; zeros where not in stance or not ok.
    states_pred: Predicted states x_1..x_N, (N, 13); NaN when not ok.
    status: QP status (controllers.qp.QPStatus).
    ok: True when the QP solved.
    build_time_s: Time to build the QP in [s].
    solve_time_s: Time the QP backend took in [s].
    problem: The QP that was solved, for inspection or recording.
    iterations: QP solver iterations.
    """

    forces: FloatArray
    forces_horizon: FloatArray
    states_pred: FloatArray
    status: QPStatus
    ok: bool
    build_time_s: float
    solve_time_s: float
    problem: QPProblem
    iterations: int = 0


@dataclass(frozen=True, eq=False)
class CondensedMPC:
    """The condensed QP and what is needed to map its solution back.

    problem: The QP over the stance forces (3 variables per stance foot-step).
    free_response: A_qp x0, (N, 13): the predicted states with zero forces.
    columns: Index of each QP variable in the flat (N × 4 × 3) force vector.
    lever_map: I_w⁻¹ [r]× of each stance foot-step, (n / 3, 3, 3).
    step_of_foot: Horizon step of each stance foot-step, (n / 3,).
    yaw: Linearisation yaw in [rad].
    """

    problem: QPProblem
    free_response: FloatArray
    columns: NDArray[np.intp]
    lever_map: FloatArray
    step_of_foot: NDArray[np.intp]
    yaw: float


class _Pattern(NamedTuple):
    """Contact-table-dependent parts of the QP (read-only arrays)."""

    pairs: NDArray[np.intp]  # flat (step, leg) index of each stance foot-step
    step: NDArray[np.intp]  # horizon step of each stance foot-step
    cols: NDArray[np.intp]  # flat (N × 4 × 3) force index of each QP variable
    tables: FloatArray  # (3, n, n): 2 dt⁴ α, 2 dt² β, constant part of H
    C: FloatArray  # friction and normal-force rows
    u: FloatArray  # their upper limits
    g_force: FloatArray | None  # −2 R U_g (force_reference "gravity")


_PATTERN_CACHE = 256  # contact tables kept per configuration; a periodic gait uses a few dozen
_PATTERNS: dict[tuple[str, float], dict[bytes, _Pattern]] = {}
"""The contact-table patterns of every ConvexMPC of this process, per (configuration, mass):
a pattern is a function of those and the table alone, so a trial reuses the patterns of the
trials before it in its process (a grid's, forked from a warmed server, those of the warm-up)."""

NATIVE_QUADPROG = "0.1.14"
"""The quadprog release whose solve_qp sim/native/mpc.cpp reproduces around its qpgen2_
(constraints.txt pins it); with another, the MPC solves on the Python path."""


def _yaw(x_ref: FloatArray) -> float:
    """Linearisation yaw: the circular mean of the reference yaw."""
    return math.atan2(float(np.sin(x_ref[:, 2]).sum()), float(np.cos(x_ref[:, 2]).sum()))


def rot_z(yaw: float) -> FloatArray:
    """Rotation matrix about z by ``yaw`` in [rad]."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class ConvexMPC:
    """Condensed convex MPC over stance-foot forces with per-step lever arms.

    cfg: Settings.
    mass: Total robot mass in [kg].
    inertia_body: Whole-body inertia about the COM in the body frame, (3, 3) in [kg·m²].
    """

    def __init__(self, cfg: MPCConfig, mass: float, inertia_body: ArrayLike) -> None:
        inertia = np.asarray(inertia_body, dtype=np.float64)
        if inertia.shape != (3, 3):
            raise ShapeError(f"inertia_body has shape {inertia.shape}, expected (3, 3)")
        if not mass > 0:
            raise ConfigError(f"mass must be > 0, got {mass}")
        if not np.allclose(inertia, inertia.T) or np.linalg.eigvalsh(inertia).min() <= 0:
            raise ConfigError("inertia_body must be symmetric positive definite")
        self.cfg = cfg
        self.mass = float(mass)
        self.inertia_body = inertia
        self._inertia_inv = np.linalg.inv(inertia)
        opts = dict(cfg.backend_options)
        if cfg.backend in ("proxsuite", "osqp"):
            # The condensed variables change meaning from solve to solve (which legs are in
            # stance at which step shifts with the gait), so the previous solution is a bad
            # start: ProxSuite then ran into its iteration limit (1.5 M inner iterations,
            # ~60 s) on problems it solves in 0.3 ms cold.
            opts.setdefault("warm_start", False)
        self.backend: QPBackend = make_backend(cfg.backend, **opts)

        N, dt = cfg.horizon, cfg.dt
        self._t = dt * np.arange(N + 1, dtype=np.float64)
        self._half_t2 = 0.5 * self._t[1:] ** 2
        self._q = np.asarray(cfg.Q, dtype=np.float64)
        k = np.arange(N)
        # L[a, k] = k − a + ½ for k ≥ a (lever of a step-a force on Θ, p at step k + 1).
        self._L = np.where(k[None, :] >= k[:, None], k[None, :] - k[:, None] + 0.5, 0.0)
        self._U = np.triu(np.ones((N, N)))
        alpha = self._L @ self._L.T  # α_ab = Σ_k L[a, k] L[b, k]
        beta = N - np.maximum(k[:, None], k[None, :]).astype(np.float64)  # β_ab
        # Per-column tables over all N × 12 force columns, indexed by the stance columns.
        step_of_col = np.repeat(k, N_U)
        axis = np.arange(N * N_U) % 3
        same_axis = axis[:, None] == axis[None, :]
        a_cols = alpha[step_of_col[:, None], step_of_col[None, :]]
        b_cols = beta[step_of_col[:, None], step_of_col[None, :]]
        q = self._q
        q_pos, q_vel = q[3:6][axis] / self.mass**2, q[9:12][axis] / self.mass**2
        const = 2.0 * same_axis * (dt**4 * a_cols * q_pos[None, :] + dt**2 * b_cols * q_vel)
        const += 2.0 * cfg.R * np.eye(N * N_U)
        self._pair_tables = np.stack([2.0 * dt**4 * a_cols, 2.0 * dt**2 * b_cols, const])
        self._q_rot = q[0:3, None]
        self._q_ang = q[6:9, None]
        self._patterns = _PATTERNS.setdefault((repr(cfg), self.mass), {})
        mu = cfg.mu
        self._friction_block = np.array(
            [
                [1.0, 0.0, -mu],
                [-1.0, 0.0, -mu],
                [0.0, 1.0, -mu],
                [0.0, -1.0, -mu],
                [0.0, 0.0, 1.0],
                [0.0, 0.0, -1.0],
            ]
        )
        self._native = self._native_mpc() if cfg.native else None

    @property
    def engine(self) -> str:
        """ "native" (the compiled build, solve and prediction) or "python"."""
        return "python" if self._native is None else "native"

    def _native_mpc(self) -> Any:
        """sim.native's `Mpc` on this controller's constants, or None where it does not apply."""
        module = sim_native.module()
        cfg = self.cfg
        if module is None or cfg.backend != "quadprog" or cfg.backend_options or cfg.horizon < 2:
            return None
        from importlib.metadata import version

        if version("quadprog") != NATIVE_QUADPROG:
            return None
        import quadprog

        return module.Mpc(
            cfg.horizon, cfg.dt, self.mass, self._q, self._L, self._U, self._t,
            self._half_t2, self._inertia_inv, self.backend.feasibility_tol, quadprog.__file__,
        )  # fmt: skip

    # ----------------------------------------------------------------------------------------

    def _pattern(self, contact: NDArray[np.bool_]) -> _Pattern:
        """Everything that depends on the contact table only (cached per table)."""
        key = contact.tobytes()
        pat = self._patterns.get(key)
        if pat is not None:
            return pat
        cfg = self.cfg
        pairs = np.flatnonzero(contact.reshape(-1))
        step = pairs // N_LEGS
        ns = pairs.size
        cols = (3 * pairs[:, None] + np.arange(3)).reshape(-1)
        tables = self._pair_tables.take(cols, axis=1).take(cols, axis=2)
        g_force = None
        if cfg.force_reference == "gravity" and ns:
            g_force = np.zeros(3 * ns)
            per_step = np.bincount(step, minlength=cfg.horizon)
            g_force[2::3] = -2.0 * cfg.R * self.mass * cfg.gravity / per_step[step]
        # Six one-sided rows per stance foot-step: friction pyramid, f_z ≤ max, −f_z ≤ −min.
        C = np.kron(np.eye(ns), self._friction_block)
        u = np.tile([0.0, 0.0, 0.0, 0.0, cfg.fz_max, -cfg.fz_min], ns)
        for a in (pairs, step, cols, tables, C, u, g_force):
            if a is not None:
                a.flags.writeable = False
        pat = _Pattern(pairs, step, cols, tables, C, u, g_force)
        if len(self._patterns) >= _PATTERN_CACHE:
            self._patterns.clear()
        self._patterns[key] = pat
        return pat

    def _check_inputs(
        self, x0: ArrayLike, x_ref: ArrayLike, feet_world: ArrayLike, contact: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
        N = self.cfg.horizon
        x0a = np.asarray(x0, dtype=np.float64).reshape(-1)
        if x0a.shape not in ((12,), (13,)):
            raise ShapeError(f"x0 has shape {x0a.shape}, expected (12,) or (13,)")
        xr = np.asarray(x_ref, dtype=np.float64)
        if xr.ndim != 2 or xr.shape[0] != N or xr.shape[1] not in (12, 13):
            raise ShapeError(f"x_ref has shape {xr.shape}, expected ({N}, 12) or ({N}, 13)")
        feet = np.asarray(feet_world, dtype=np.float64)
        if feet.shape != (N, N_LEGS, 3):
            raise ShapeError(f"feet_world has shape {feet.shape}, expected ({N}, 4, 3)")
        con = np.asarray(contact, dtype=bool)
        if con.shape != (N, N_LEGS):
            raise ShapeError(f"contact has shape {con.shape}, expected ({N}, 4)")
        x = np.empty(N_STATE)
        x[:12] = x0a[:12]
        x[12] = -self.cfg.gravity
        return x, xr, feet, con

    def condense(
        self, x0: ArrayLike, x_ref: ArrayLike, feet_world: ArrayLike, contact: ArrayLike
    ) -> CondensedMPC:
        """Build the condensed QP (see the module docstring for the conventions).

        x0: Current state (12,) or (13,); a 13th entry is replaced by −g.
        x_ref: Reference of x_1..x_N, (N, 12) or (N, 13); a 13th column is ignored.
        feet_world: World position of each foot at each step, (N, 4, 3) in [m]; only stance
            entries are read (swing entries may be NaN).
        contact: Stance flag of each foot at each step, (N, 4).

        The block of B_qp that maps the force of a foot at step j to x_{k+1} (k ≥ j) is
        A_d^(k−j) Γ B_c,j; with A³ = 0 (and A² B_c = 0) it reads, with c = (k − j + ½) dt²,
        Θ: c R_zᵀ I_w⁻¹[r]×,  p: c/m,  ω: dt I_w⁻¹[r]×,  v: dt/m. H and g are assembled from
        these per-foot 3×3 blocks and the scalar sums α_ab = Σ_k c_ka c_kb / dt⁴ and
        β_ab = N − max(a, b), never forming B_qp.
        """
        cfg = self.cfg
        N, dt, m = cfg.horizon, cfg.dt, self.mass
        x, xr, feet, con = self._check_inputs(x0, x_ref, feet_world, contact)

        yaw = _yaw(xr)
        Rz = rot_z(yaw)
        I_inv = Rz @ self._inertia_inv @ Rz.T  # I_w⁻¹

        # Stance foot-steps (QP variables come in the order of the flat (N, 4, 3) forces).
        pat = self._pattern(con)
        step, ns, n = pat.step, pat.step.size, pat.cols.size

        # Lever arms r = foot − COM at the start of the step; M = I_w⁻¹ [r]×, K = R_zᵀ M.
        com = np.empty((N, 3))
        com[0] = x[3:6]
        com[1:] = xr[:-1, 3:6]
        r = feet.reshape(-1, 3)[pat.pairs] - com[step]
        skew = np.zeros((ns, 9))
        skew[:, 1], skew[:, 2], skew[:, 3] = -r[:, 2], r[:, 1], r[:, 2]
        skew[:, 5], skew[:, 6], skew[:, 7] = -r[:, 0], -r[:, 1], r[:, 0]
        M = I_inv @ skew.reshape(ns, 3, 3)  # (ns, 3, 3)
        K = Rz.T @ M
        Mst = M.transpose(1, 0, 2).reshape(3, n)
        Kst = K.transpose(1, 0, 2).reshape(3, n)

        # H = 2 (B_qpᵀ S B_qp + R I): per-column tables hold 2 dt⁴ α, 2 dt² β and the
        # position/velocity/R terms, which depend on the steps only.
        tab = pat.tables
        H = tab[0] * (Kst.T @ (self._q_rot * Kst))
        H += tab[1] * (Mst.T @ (self._q_ang * Mst))
        H += tab[2]

        # g = 2 B_qpᵀ S (A_qp x0 − X_ref) (+ the pull of R towards the gravity forces).
        free = self._free_response(x, Rz)
        err = (free[:, :12] - xr[:, :12]) * self._q
        w_lever = self._L @ err[:, 0:6]  # Σ_k (k − a + ½) S e_k for Θ and p, per step a
        w_flat = self._U @ err[:, 6:12]  # Σ_k S e_k for ω and v
        w_rot = np.concatenate([w_lever[:, 0:3], w_flat[:, 0:3]], axis=1)[step]  # (ns, 6)
        KM = np.concatenate([(2.0 * dt * dt) * K, (2.0 * dt) * M], axis=1)  # (ns, 6, 3)
        gp = np.einsum("pcd,pc->pd", KM, w_rot)
        gp += ((2.0 * dt * dt / m) * w_lever[:, 3:6] + (2.0 * dt / m) * w_flat[:, 3:6])[step]
        g = gp.reshape(-1)
        if pat.g_force is not None:
            g += pat.g_force

        problem = QPProblem(H=H, g=g, C=pat.C, u=pat.u)
        return CondensedMPC(
            problem=problem,
            free_response=free,
            columns=pat.cols,
            lever_map=M,
            step_of_foot=step,
            yaw=yaw,
        )

    def _free_response(self, x: FloatArray, Rz: FloatArray) -> FloatArray:
        """A_d^(k+1) x0 for k = 0..N−1, in closed form, (N, 13)."""
        d1 = np.zeros(N_STATE)  # A x0
        d1[0:3] = Rz.T @ x[6:9]
        d1[3:6] = x[9:12]
        d1[11] = x[12]
        free = x + self._t[1:, None] * d1
        free[:, 5] += self._half_t2 * x[12]  # ½ t² A² x0
        return free

    def predict(self, cond: CondensedMPC, u: FloatArray) -> FloatArray:
        """Predicted states x_1..x_N, (N, 13), for the QP variables ``u`` (stance forces)."""
        N, dt, m = self.cfg.horizon, self.cfg.dt, self.mass
        f = u.reshape(-1, 3)
        lever = cond.lever_map  # M f, summed over d in order (sim.native's order too)
        torque = lever[:, :, 0] * f[:, None, 0] + lever[:, :, 1] * f[:, None, 1]
        torque += lever[:, :, 2] * f[:, None, 2]
        tau = np.zeros((N, 3))
        force = np.zeros((N, 3))
        np.add.at(tau, cond.step_of_foot, torque)
        np.add.at(force, cond.step_of_foot, f)
        x = cond.free_response.copy()
        Rz = rot_z(cond.yaw)
        x[:, 0:3] += (dt * dt) * (self._L.T @ tau) @ Rz
        x[:, 3:6] += (dt * dt / m) * (self._L.T @ force)
        x[:, 6:9] += dt * (self._U.T @ tau)
        x[:, 9:12] += (dt / m) * (self._U.T @ force)
        return x

    def solve(
        self, x0: ArrayLike, x_ref: ArrayLike, feet_world: ArrayLike, contact: ArrayLike
    ) -> MPCSolution:
        """Build and solve the MPC QP (arguments as in :meth:`condense`).

        Never raises on a numerical failure: a failed QP gives ``ok`` False, zero forces and
        the QP's status; the caller applies its fallback.
        """
        if self._native is not None:
            return self._solve_native(x0, x_ref, feet_world, contact)
        N = self.cfg.horizon
        t0 = time.perf_counter()
        cond = self.condense(x0, x_ref, feet_world, contact)
        build_time = time.perf_counter() - t0
        flat = np.zeros(N * N_U)
        if cond.columns.size == 0:  # nothing in stance over the whole horizon: nothing to solve
            return MPCSolution(
                forces=np.zeros((N_LEGS, 3)),
                forces_horizon=flat.reshape(N, N_LEGS, 3),
                states_pred=cond.free_response,
                status="solved",
                ok=True,
                build_time_s=build_time,
                solve_time_s=0.0,
                problem=cond.problem,
            )
        result = self.backend.solve(cond.problem)
        if result.ok:
            flat[cond.columns] = result.x
            pred = self.predict(cond, result.x)
        else:
            pred = np.full((N, N_STATE), np.nan)
        horizon = flat.reshape(N, N_LEGS, 3)
        return MPCSolution(
            forces=horizon[0].copy(),
            forces_horizon=horizon,
            states_pred=pred,
            status=result.status,
            ok=result.ok,
            build_time_s=build_time,
            solve_time_s=result.solve_time_s,
            problem=cond.problem,
            iterations=result.iterations,
        )

    def _solve_native(
        self, x0: ArrayLike, x_ref: ArrayLike, feet_world: ArrayLike, contact: ArrayLike
    ) -> MPCSolution:
        """:meth:`solve` through sim.native's `Mpc`: the same checks, pattern and yaw here,
        the condensing, the quadprog solve with its checks and the prediction compiled."""
        t0 = time.perf_counter()
        x, xr, feet, con = self._check_inputs(x0, x_ref, feet_world, contact)
        pat = self._pattern(con)
        assert self._native is not None
        status, iterations, H, g, horizon, pred, _, solve_s = self._native.solve(
            x, xr, feet, _yaw(xr), pat.pairs, pat.step, pat.cols, pat.tables, pat.C, pat.u,
            pat.g_force,
        )  # fmt: skip
        ok = status == "solved"
        return MPCSolution(
            forces=horizon[0].copy(),
            forces_horizon=horizon,
            states_pred=pred,
            status=status,
            ok=ok,
            build_time_s=time.perf_counter() - t0 - solve_s,
            solve_time_s=solve_s,
            problem=QPProblem(H=H, g=g, C=pat.C, u=pat.u),
            iterations=iterations,
        )
