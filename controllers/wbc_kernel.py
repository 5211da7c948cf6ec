"""The whole-body QP's per-tick elementwise arithmetic, compiled (numba).

`controllers.wbc.WholeBodyController.compute` spent most of its time in ~40 numpy calls on
arrays of 3 to 30 entries (~1 µs of call overhead each), around a ~20 µs Pinocchio floor.
`assemble` does every elementwise step of them in one call, with the same operations in the
same order, so the result is bit for bit numpy's; the sums (matrix products) stay numpy's,
whose summation order a loop would not reproduce. Compiled once per machine and cached next
to this file (numba's `cache=True`); a fresh checkout compiles on its first call (seconds).
"""

from __future__ import annotations

from numba import njit

NV = 18
"""Velocity dimension of the floating-base quadruped (6 + 12)."""
J0 = 6
"""First joint column of the velocity vector (Pinocchio's floating base comes first)."""


@njit(cache=True, nogil=True)
def assemble(
    M, h, Jt, dJv, rows, damping, v, tau_max, wt, gains, E, omega, foot_vel,
    com_acc, com_ref, vcom_ref, com, vcom, acom, ang_acc, omega_ref,
    foot_acc, foot_ref, foot_pos, foot_vel_ref, f_mpc,
    A, b, C, lo, up, hj, rt, Jw, g,
):  # fmt: skip
    """Fill the QP's equalities (A, b), torque rows (C[0:12], lo[0:12], up[0:12]), the task
    references rt, the weighted task Jacobian Jw = diag(wt) Jt, the force and posture parts of
    g and the joint bias `hj`, in place: every elementwise step of the numpy assembly with the
    same operations in the same order (bit for bit the same; numba's default is no fused
    multiply-add). The sums (H's Jtᵀ Jw, g's Jwᵀ rt, J v, R v, R_ref Rᵀ) stay numpy's.

    Jt (18, nv): the task Jacobian (rows 0:3 the COM Jacobian, 3:6 R in columns 3:6, 6:18 the
    stacked foot Jacobians Jc); dJv (12,): the feet's J̇ v; rows (12,): 1 on a stance foot's
    rows, 0 on a swing foot's; wt (18,): task weights; gains (6, 3): kp_com, kd_com, kp_ori,
    kd_ori, (kp_swing, kd_swing, w_force), (w_posture, kp_posture, kd_posture); E (3, 3):
    R_ref Rᵀ; omega (3,): R v[3:6]; foot_vel (12,): Jc v; then the COM's reference
    acceleration, position, velocity, its measured position, velocity and bias acceleration,
    the base's angular-acceleration and angular-velocity references (3,), the swing feet's
    acceleration, position and velocity references around the measured foot positions and
    the MPC's forces (4, 3)."""
    nv = NV
    for k in range(12):
        hj[k] = h[J0 + k] + damping[k] * v[J0 + k]
    # equalities: floating-base dynamics rows, then stance feet fixed (swing rows zero)
    for r in range(6):
        for c in range(nv):
            A[r, c] = M[r, c]
        for c in range(12):
            A[r, nv + c] = -Jt[6 + c, r]
        b[r] = -h[r]
    for r in range(12):
        s = rows[r]
        for c in range(nv):
            A[6 + r, c] = Jt[6 + r, c] * s
        b[6 + r] = -(dJv[r] * s)
    # torque-limit rows: M_j q̈ − J_jᵀ f within −τmax − h_j .. τmax − h_j
    for r in range(12):
        for c in range(nv):
            C[r, c] = M[J0 + r, c]
        for c in range(12):
            C[r, nv + c] = -Jt[6 + c, J0 + r]
        lo[r] = -tau_max[r] - hj[r]
        up[r] = tau_max[r] - hj[r]
    # task references
    for k in range(3):
        rt[k] = (
            com_acc[k]
            + gains[0, k] * (com_ref[k] - com[k])
            + gains[1, k] * (vcom_ref[k] - vcom[k])
            - acom[k]
        )
    e0 = 0.5 * (E[2, 1] - E[1, 2])
    e1 = 0.5 * (E[0, 2] - E[2, 0])
    e2 = 0.5 * (E[1, 0] - E[0, 1])
    rt[3] = ang_acc[0] + gains[2, 0] * e0 + gains[3, 0] * (omega_ref[0] - omega[0])
    rt[4] = ang_acc[1] + gains[2, 1] * e1 + gains[3, 1] * (omega_ref[1] - omega[1])
    rt[5] = ang_acc[2] + gains[2, 2] * e2 + gains[3, 2] * (omega_ref[2] - omega[2])
    kp_sw, kd_sw = gains[4, 0], gains[4, 1]
    for r in range(12):
        i, j = r // 3, r % 3
        rt[6 + r] = (
            foot_acc[i, j]
            + kp_sw * (foot_ref[i, j] - foot_pos[i, j])
            + kd_sw * (foot_vel_ref[i, j] - foot_vel[r])
            - dJv[r]
        )
    for r in range(18):
        w = wt[r]
        for c in range(nv):
            Jw[r, c] = Jt[r, c] * w
    # g's force part (its q̈ part comes after numpy's product Jwᵀ rt: `task_gradient`)
    w_f = gains[4, 2]
    for k in range(12):
        g[nv + k] = f_mpc[k // 3, k % 3] * -w_f


@njit(cache=True, nogil=True)
def task_gradient(g, Jw_rt, v, qj, q_nom, gains):
    """g[0:nv] = −(Jwᵀ rt), then g[joints] −= w (kp (q_nom − q) − kd q̇), in place."""
    for i in range(NV):
        g[i] = -Jw_rt[i]
    w_p, kp_p, kd_p = gains[5, 0], gains[5, 1], gains[5, 2]
    for k in range(12):
        g[J0 + k] -= w_p * (kp_p * (q_nom[k] - qj[k]) - kd_p * v[J0 + k])
