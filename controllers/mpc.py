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
stance foot and step |f_x| ≤ μ f_z, |f_y| ≤ μ f_z, f_z,min ≤ f_z ≤ f_z,max.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controllers.exceptions import ConfigError, ShapeError
from controllers.qp import QPBackend, QPProblem, QPStatus, check_backend_name, make_backend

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
    backend: str = "daqp"
    """QP backend name (controllers.qp.backend_names()); DAQP was the fastest here."""
    backend_options: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    """Options passed to controllers.qp.make_backend."""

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

    problem: The QP over the stance forces.
    free_response: A_qp x0, (N, 13): the predicted states with zero forces.
    B_qp: Input-to-state map, (13 N, n) with n = 3 × number of stance foot-steps.
    columns: Index of each QP variable in the flat (N × 12) force vector.
    """

    problem: QPProblem
    free_response: FloatArray
    B_qp: FloatArray
    columns: NDArray[np.intp]


def rot_z(yaw: float) -> FloatArray:
    """Rotation matrix about z by ``yaw`` in [rad]."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def continuous_state_matrix(yaw: float) -> FloatArray:
    """Continuous-time A (13, 13) of the linearised single-rigid-body model."""
    A = np.zeros((N_STATE, N_STATE))
    A[0:3, 6:9] = rot_z(yaw).T
    A[3:6, 9:12] = np.eye(3)
    A[11, 12] = 1.0
    return A


def zoh_series(A: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """``(expm(A dt), ∫₀^dt expm(A s) ds)`` for a matrix with A³ = 0 (exact)."""
    A2 = A @ A
    eye = np.eye(A.shape[0])
    return eye + A * dt + A2 * (dt * dt / 2), eye * dt + A * (dt * dt / 2) + A2 * (dt**3 / 6)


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
        self.backend: QPBackend = make_backend(cfg.backend, **dict(cfg.backend_options))

        N, dt = cfg.horizon, cfg.dt
        self._t = dt * np.arange(N + 1, dtype=np.float64)  # m dt for the powers A_d^m
        weights = np.append(np.asarray(cfg.Q, dtype=np.float64), 0.0)
        self._s = np.tile(weights, N)  # diagonal of S over the stacked X
        kk, jj = np.tril_indices(N)
        self._kk, self._jj, self._dd = kk, jj, kk - jj
        self._B_full = np.zeros((N, N_STATE, N, N_U))  # upper blocks stay zero
        self._cons: dict[int, tuple[FloatArray, FloatArray, FloatArray]] = {}
        mu = cfg.mu
        self._friction_block = np.array(
            [
                [1.0, 0.0, -mu],
                [-1.0, 0.0, -mu],
                [0.0, 1.0, -mu],
                [0.0, -1.0, -mu],
                [0.0, 0.0, 1.0],
            ]
        )

    # ----------------------------------------------------------------------------------------

    def _constraints(self, n_stance: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Block-diagonal friction pyramid and normal-force limits (cached per stance count)."""
        cached = self._cons.get(n_stance)
        if cached is None:
            C = np.kron(np.eye(n_stance), self._friction_block)
            lo = np.tile([-np.inf, -np.inf, -np.inf, -np.inf, self.cfg.fz_min], n_stance)
            hi = np.tile([0.0, 0.0, 0.0, 0.0, self.cfg.fz_max], n_stance)
            for a in (C, lo, hi):
                a.flags.writeable = False
            cached = (C, lo, hi)
            self._cons[n_stance] = cached
        return cached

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
        """
        cfg = self.cfg
        N, dt = cfg.horizon, cfg.dt
        x, xr, feet, con = self._check_inputs(x0, x_ref, feet_world, contact)

        # Linearisation yaw: circular mean of the reference yaw.
        yaw = math.atan2(float(np.sin(xr[:, 2]).sum()), float(np.cos(xr[:, 2]).sum()))
        Rz = rot_z(yaw)
        I_inv = Rz @ self._inertia_inv @ Rz.T
        A = continuous_state_matrix(yaw)
        A2 = A @ A
        _, Gamma = zoh_series(A, dt)

        # Lever arms r_i(k) = foot − COM at the start of step k; world-frame skew matrices.
        com = np.empty((N, 3))
        com[0] = x[3:6]
        com[1:] = xr[:-1, 3:6]
        r = feet - com[:, None, :]  # (N, 4, 3)
        skew = np.zeros((N, N_LEGS, 3, 3))
        skew[..., 0, 1], skew[..., 0, 2] = -r[..., 2], r[..., 1]
        skew[..., 1, 0], skew[..., 1, 2] = r[..., 2], -r[..., 0]
        skew[..., 2, 0], skew[..., 2, 1] = -r[..., 1], r[..., 0]
        Bc = np.zeros((N, N_STATE, N_LEGS, 3))
        Bc[:, 6:9] = np.einsum("ab,klbc->kalc", I_inv, skew)
        Bc[:, 9:12] = np.eye(3)[None, :, None, :] / self.mass
        Bd = Gamma @ Bc.reshape(N, N_STATE, N_U)  # (N, 13, 12)

        # A_d^m Bd_j = Bd_j + (m dt) A Bd_j + (m dt)²/2 A² Bd_j, for the lower blocks only.
        t = self._t[self._dd][:, None, None]
        Bj = Bd[self._jj]
        blocks = Bj + t * (A @ Bj) + (0.5 * t * t) * (A2 @ Bj)
        B_full = self._B_full
        B_full[self._kk, :, self._jj, :] = blocks
        cols = np.flatnonzero(np.repeat(con.reshape(-1), 3))
        B_qp = B_full.reshape(N * N_STATE, N * N_U)[:, cols]

        # Free response x_{k+1} = A_d^{k+1} x0.
        tk = self._t[1:, None]
        free = x[None, :] + tk * (A @ x)[None, :] + (0.5 * tk * tk) * (A2 @ x)[None, :]
        err = free.reshape(-1) - self._stack_ref(xr, x[12])
        SB = B_qp * self._s[:, None]
        n = cols.size
        H = 2.0 * (B_qp.T @ SB)
        H[np.diag_indices(n)] += 2.0 * cfg.R
        g = 2.0 * (SB.T @ err)
        C, lo, hi = self._constraints(n // 3)
        problem = QPProblem(H=H, g=g, C=C, l=lo, u=hi)
        return CondensedMPC(problem=problem, free_response=free, B_qp=B_qp, columns=cols)

    def _stack_ref(self, xr: FloatArray, gravity_state: float) -> FloatArray:
        N = self.cfg.horizon
        X = np.empty((N, N_STATE))
        X[:, :12] = xr[:, :12]
        X[:, 12] = gravity_state
        return X.reshape(-1)

    def solve(
        self, x0: ArrayLike, x_ref: ArrayLike, feet_world: ArrayLike, contact: ArrayLike
    ) -> MPCSolution:
        """Build and solve the MPC QP (arguments as in :meth:`condense`).

        Never raises on a numerical failure: a failed QP gives ``ok`` False, zero forces and
        the QP's status; the caller applies its fallback.
        """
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
            pred = cond.free_response + (cond.B_qp @ result.x).reshape(N, N_STATE)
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
