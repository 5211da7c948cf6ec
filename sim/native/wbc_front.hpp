// controllers.wbc's compiled front (the class behind sim.native's Front): the whole-body QP's
// set-up, DAQP's solve and the fault detector's arithmetic; wbc_front.cpp binds it and
// tick.cpp drives it from the stack's compiled nominal tick.
#pragma once

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <string>

#include <pybind11/eigen.h>

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/compute-all-terms.hpp>
#include <pinocchio/algorithm/frames.hpp>

#include "libs.hpp"

namespace native {

namespace pin = pinocchio;


constexpr int NV = 18;  // velocity dimension (6 + 12); controllers.wbc_kernel.NV
constexpr int J0 = 6;   // first joint column; controllers.wbc_kernel.J0
constexpr int NX = NV + 12;
constexpr int NE = 18, NI = 32;  // equality and inequality rows of the QP

class Front {
 public:
  Front(py::object model, py::object data, std::array<int, 4> feet,
        py::array Jt, py::array dJv, py::array A, py::array b, py::array C, py::array lo,
        py::array up, py::array hj, py::array rt, py::array Jw, py::array g, py::array H,
        py::array Hc_qq, py::array JtJw, py::array wt, py::array damping, py::array gains,
        py::array q_nom)
      : model_obj_(model), data_obj_(data), feet_(feet),
        keep_{Jt, dJv, A, b, C, lo, up, hj, rt, Jw, g, H, Hc_qq, JtJw, wt, damping, gains, q_nom} {
    m_ = &unwrap<pin::Model>(model, "Model");
    d_ = &unwrap<pin::Data>(data, "Data");
    if (m_->nv != NV || m_->nq != NV + 1) {
      throw std::invalid_argument("the WBC front expects nq = 19, nv = 18");
    }
    gemm_ = blas().gemm;
    gemv_ = blas().gemv;
    Jt_ = bound(Jt, 18 * NV, "Jt");
    dJv_ = bound(dJv, 12, "dJv");
    A_ = bound(A, 18 * NX, "A");
    b_ = bound(b, 18, "b");
    C_ = bound(C, 32 * NX, "C");
    lo_ = bound(lo, 32, "lo");
    up_ = bound(up, 32, "up");
    hj_ = bound(hj, 12, "hj");
    rt_ = bound(rt, 18, "rt");
    Jw_ = bound(Jw, 18 * NV, "Jw");
    g_ = bound(g, NX, "g");
    H_ = bound(H, NX * NX, "H");
    Hc_ = bound(Hc_qq, NV * NV, "Hc_qq");
    JtJw_ = bound(JtJw, NV * NV, "JtJw");
    wt_ = bound(wt, 18, "wt");
    damping_ = bound(damping, 12, "damping");
    gains_ = bound(gains, 18, "gains");
    q_nom_ = bound(q_nom, 12, "q_nom");
    J6_.setZero(6, NV);
  }

  // Pinocchio's terms and the foot Jacobians into data and Jt / dJv (the first lines of
  // WholeBodyController.compute).
  void terms(const Eigen::Ref<const Eigen::VectorXd>& q,
             const Eigen::Ref<const Eigen::VectorXd>& v) {
    if (q.size() != NV + 1 || v.size() != NV) throw std::invalid_argument("terms: q (19), v (18)");
    terms_raw(q.data(), v.data());
  }

  void terms_raw(const double* q_p, const double* v_p) {
    const Eigen::Map<const Eigen::VectorXd> q(q_p, NV + 1), v(v_p, NV);
    pin::Model& m = *m_;
    pin::Data& d = *d_;
    d.M.fill(0.0);
    pin::computeAllTerms(m, d, q, v);
    d.M.triangularView<Eigen::StrictlyLower>() =
        d.M.transpose().triangularView<Eigen::StrictlyLower>();
    a0_.setZero(NV);
    pin::centerOfMass(m, d, q, v, a0_, true);
    for (int i = 0; i < 4; ++i) {
      J6_.setZero();
      pin::getFrameJacobian(m, d, feet_[i], pin::LOCAL_WORLD_ALIGNED, J6_);
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < NV; ++c) {
          Jt_[(6 + 3 * i + r) * NV + c] = J6_(r, c);
        }
      }
      const pin::Motion acc =
          pin::getFrameClassicalAcceleration(m, d, feet_[i], pin::LOCAL_WORLD_ALIGNED);
      for (int r = 0; r < 3; ++r) {
        dJv_[3 * i + r] = acc.linear()[r];
      }
    }
  }

  // Everything from `Jt[0:3] = d.Jcom` to `task_gradient`, after `terms`.
  // (the stance pattern's row mask is `pattern`'s)
  void assemble(Arr v_a, Arr q_a, Arr tau_max_a, Arr Rref_a, Arr R_a, Arr com_acc_a,
                Arr com_ref_a, Arr vcom_ref_a, Arr ang_acc_a, Arr omega_ref_a, Arr foot_acc_a,
                Arr foot_ref_a, Arr foot_pos_a, Arr foot_vel_ref_a, Arr f_mpc_a) {
    assemble_raw(in(v_a, NV, "v"), in(q_a, NV + 1, "q"), in(tau_max_a, 12, "tau_max"),
                 in(Rref_a, 9, "Rref"), in(R_a, 9, "R"), in(com_acc_a, 3, "com_acc"),
                 in(com_ref_a, 3, "com_ref"), in(vcom_ref_a, 3, "vcom_ref"),
                 in(ang_acc_a, 3, "ang_acc"), in(omega_ref_a, 3, "omega_ref"),
                 in(foot_acc_a, 12, "foot_acc"), in(foot_ref_a, 12, "foot_ref"),
                 in(foot_pos_a, 12, "foot_pos"), in(foot_vel_ref_a, 12, "foot_vel_ref"),
                 in(f_mpc_a, 12, "f_mpc"));
  }

  void assemble_raw(const double* v, const double* q, const double* tau_max, const double* Rref,
                    const double* R, const double* com_acc, const double* com_ref,
                    const double* vcom_ref, const double* ang_acc, const double* omega_ref,
                    const double* foot_acc, const double* foot_ref, const double* foot_pos,
                    const double* foot_vel_ref, const double* f_mpc) {
    const double* rows = rows_;
    const pin::Data& d = *d_;
    double* Jt = Jt_;
    // Jt[0:3] = d.Jcom; Jt[3:6, 3:6] = R
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < NV; ++c) {
        Jt[r * NV + c] = d.Jcom(r, c);
      }
      for (int c = 0; c < 3; ++c) {
        Jt[(3 + r) * NV + 3 + c] = R[3 * r + c];
      }
    }
    // the products numpy's dot makes: E = R_ref Rᵀ, omega = R v[3:6], foot_vel = Jc v
    alignas(64) double E[9];
    alignas(64) double omega[3];
    alignas(64) double foot_vel[12];
    gemm_(kRowMajor, kNoTrans, kTrans, 3, 3, 3, 1.0, Rref, 3, R, 3, 0.0, E, 3);
    gemv_(kRowMajor, kNoTrans, 3, 3, 1.0, R, 3, v + 3, 1, 0.0, omega, 1);
    gemv_(kRowMajor, kNoTrans, 12, NV, 1.0, Jt + 6 * NV, NV, v, 1, 0.0, foot_vel, 1);
    const double* gains = gains_;
    double* A = A_;
    double* C = C_;
    // controllers.wbc_kernel.assemble, statement for statement
    for (int k = 0; k < 12; ++k) {
      hj_[k] = d.nle[J0 + k] + damping_[k] * v[J0 + k];
    }
    for (int r = 0; r < 6; ++r) {
      for (int c = 0; c < NV; ++c) {
        A[r * NX + c] = d.M(r, c);
      }
      for (int c = 0; c < 12; ++c) {
        A[r * NX + NV + c] = -Jt[(6 + c) * NV + r];
      }
      b_[r] = -d.nle[r];
    }
    for (int r = 0; r < 12; ++r) {
      const double s = rows[r];
      for (int c = 0; c < NV; ++c) {
        A[(6 + r) * NX + c] = Jt[(6 + r) * NV + c] * s;
      }
      b_[6 + r] = -(dJv_[r] * s);
    }
    for (int r = 0; r < 12; ++r) {
      for (int c = 0; c < NV; ++c) {
        C[r * NX + c] = d.M(J0 + r, c);
      }
      for (int c = 0; c < 12; ++c) {
        C[r * NX + NV + c] = -Jt[(6 + c) * NV + J0 + r];
      }
      lo_[r] = -tau_max[r] - hj_[r];
      up_[r] = tau_max[r] - hj_[r];
    }
    const Eigen::Vector3d com = d.com[0], vcom = d.vcom[0], acom = d.acom[0];
    for (int k = 0; k < 3; ++k) {
      rt_[k] = com_acc[k] + gains[k] * (com_ref[k] - com[k]) +
               gains[3 + k] * (vcom_ref[k] - vcom[k]) - acom[k];
    }
    const double e0 = 0.5 * (E[7] - E[5]);
    const double e1 = 0.5 * (E[2] - E[6]);
    const double e2 = 0.5 * (E[3] - E[1]);
    rt_[3] = ang_acc[0] + gains[6] * e0 + gains[9] * (omega_ref[0] - omega[0]);
    rt_[4] = ang_acc[1] + gains[7] * e1 + gains[10] * (omega_ref[1] - omega[1]);
    rt_[5] = ang_acc[2] + gains[8] * e2 + gains[11] * (omega_ref[2] - omega[2]);
    const double kp_sw = gains[12], kd_sw = gains[13];
    for (int r = 0; r < 12; ++r) {
      rt_[6 + r] = foot_acc[r] + kp_sw * (foot_ref[r] - foot_pos[r]) +
                   kd_sw * (foot_vel_ref[r] - foot_vel[r]) - dJv_[r];
    }
    for (int r = 0; r < 18; ++r) {
      const double w = wt_[r];
      for (int c = 0; c < NV; ++c) {
        Jw_[r * NV + c] = Jt[r * NV + c] * w;
      }
    }
    const double w_f = gains[14];
    for (int k = 0; k < 12; ++k) {
      g_[NV + k] = f_mpc[k] * -w_f;
    }
    // H[0:nv, 0:nv] = Hc_qq + Jtᵀ Jw
    gemm_(kRowMajor, kTrans, kNoTrans, NV, NV, 18, 1.0, Jt, NV, Jw_, NV, 0.0, JtJw_, NV);
    for (int r = 0; r < NV; ++r) {
      for (int c = 0; c < NV; ++c) {
        H_[r * NX + c] = Hc_[r * NV + c] + JtJw_[r * NV + c];
      }
    }
    // controllers.wbc_kernel.task_gradient(g, Jwᵀ rt, v, q[7:19], q_nom, gains)
    alignas(64) double Jw_rt[NV];
    gemv_(kRowMajor, kTrans, 18, NV, 1.0, Jw_, NV, rt_, 1, 0.0, Jw_rt, 1);
    for (int i = 0; i < NV; ++i) {
      g_[i] = -Jw_rt[i];
    }
    const double w_p = gains[15], kp_p = gains[16], kd_p = gains[17];
    for (int k = 0; k < 12; ++k) {
      g_[J0 + k] -= w_p * (kp_p * (q_nom_[k] - q[7 + k]) - kd_p * v[J0 + k]);
    }
  }

  // Bind DaqpHot's stacked constraint matrix, bounds and sense, daqp.solve's default
  // settings (read off its signature by the caller) and HotQP.tol.
  void bind_daqp(const std::string& library, py::array stacked, py::array bu, py::array bl,
                 py::array sense, py::dict settings, double tol) {
    quadprog_ = reinterpret_cast<daqp_quadprog_t>(loaded_symbol(library, "daqp_quadprog"));
    if (bound(stacked, (NE + NI) * NX, "stacked") != A_ || C_ != A_ + NE * NX) {
      throw std::invalid_argument("stacked: A and C must be its two views");
    }
    bu_ = bound(bu, NE + NI, "bu");
    bl_ = bound(bl, NE + NI, "bl");
    if (!(sense.dtype().is(py::dtype::of<int32_t>()) && (sense.flags() & py::array::c_style) &&
          sense.size() == NE + NI && sense.writeable())) {
      throw std::invalid_argument("sense: not a writeable C-contiguous int32 array of 50");
    }
    sense_ = static_cast<int*>(sense.request().ptr);
    keep_daqp_ = {stacked, bu, bl, sense};
    st_ = daqp_settings(settings);
    tol_ = tol;
  }

  // HotQP.solve + DaqpHot._solve on the assembled QP, then the torques of
  // WholeBodyController.compute (solved only): (x, status, iterations, solve time [s], tau).
  py::tuple solve() {
    py::array_t<double> x_a(NX);
    alignas(64) double tau[12];
    bool have_tau = false;
    double seconds = 0.0;
    const char* status = solve_raw(x_a.mutable_data(), tau, &have_tau, &seconds);
    py::object tau_obj = py::none();
    if (have_tau) {
      py::array_t<double> tau_a(12);
      std::copy(tau, tau + 12, tau_a.mutable_data());
      tau_obj = tau_a;
    }
    return py::make_tuple(x_a, py::str(status), iterations_, seconds, tau_obj);
  }

  const char* solve_raw(double* x, double* tau, bool* have_tau, double* seconds) {
    const auto t0 = std::chrono::steady_clock::now();
    if (quadprog_ == nullptr) throw std::runtime_error("bind_daqp was not called");
    const char* status = "solved";
    bool crossed = false;
    for (int i = 0; i < NI; ++i) {
      if (lo_[i] > up_[i]) crossed = true;
    }
    if (crossed) {
      for (int i = 0; i < NX; ++i) x[i] = std::nan("");
      status = "infeasible";
    } else {
      // controllers.hotqp.daqp_bounds
      for (int i = 0; i < NE; ++i) {
        bu_[i] = b_[i];
        bl_[i] = b_[i];
      }
      for (int i = 0; i < NI; ++i) {
        bu_[NE + i] = 1e30 < up_[i] ? 1e30 : up_[i];  // Python's min / max
        bl_[NE + i] = -1e30 > lo_[i] ? -1e30 : lo_[i];
      }
      double lam[NE + NI];
      DaqpProblem qp{NX, NE + NI, 0, H_, g_, A_, bu_, bl_, sense_, nullptr, 0, 0};
      DaqpResult res{x, lam, 0.0, 0.0, 0, 0, 0, 0.0, 0.0};
      DaqpSettings st = st_;
      quadprog_(&res, &qp, &st);
      iterations_ = res.iter;
      status = (res.exitflag == 1 || res.exitflag == 2) ? "solved"
               : res.exitflag == -1                     ? "infeasible"
                                                        : "error";
      if (res.exitflag == 1 || res.exitflag == 2) {
        status = check(x);
      }
    }
    *seconds = seconds_since(t0);
    *have_tau = status[0] == 's';  // "solved"
    if (*have_tau) {
      // tau = M[jv] @ qdd + hj - Jt[6:18, jv].T @ f
      alignas(64) double Mq[12];
      alignas(64) double Jf[12];
      gemv_(kRowMajor, kTrans, NV, 12, 1.0, d_->M.data() + J0, NV, x, 1, 0.0, Mq, 1);
      gemv_(kRowMajor, kTrans, 12, 12, 1.0, Jt_ + 6 * NV + J0, NV, x + NV, 1, 0.0, Jf, 1);
      for (int k = 0; k < 12; ++k) tau[k] = (Mq[k] + hj_[k]) - Jf[k];
    }
    return status;
  }

  // WholeBodyController._stance_pattern and its writes, when the stance changes: the row
  // mask, the swing feet's force identity in A, the 20 friction / normal-force bounds and
  // the swing task weights.
  void set_pattern_config(double fz_min, double fz_max, double w_swing) {
    fz_min_ = fz_min;
    fz_max_ = fz_max;
    w_swing_ = w_swing;
    key_ = -1;
  }
  void reset_pattern() { key_ = -1; }
  void pattern(const py::array_t<bool, py::array::c_style | py::array::forcecast>& stance) {
    if (stance.size() != 4) throw std::invalid_argument("stance: 4 flags");
    pattern_raw(stance.data());
  }
  void pattern_raw(const bool* stance) {
    const int key = stance[0] | stance[1] << 1 | stance[2] << 2 | stance[3] << 3;
    if (key == key_) return;
    key_ = key;
    for (int r = 0; r < 12; ++r) rows_[r] = stance[r / 3] ? 1.0 : 0.0;
    for (int r = 0; r < 12; ++r) {
      for (int c = 0; c < 12; ++c) A_[(6 + r) * NX + NV + c] = r == c ? 1.0 - rows_[r] : 0.0;
    }
    for (int i = 0; i < 4; ++i) {
      for (int j = 0; j < 5; ++j) {
        lo_[12 + 5 * i + j] = -1e20;
        up_[12 + 5 * i + j] = stance[i] ? 0.0 : 1e20;
      }
      if (stance[i]) {
        lo_[12 + 5 * i + 4] = fz_min_;
        up_[12 + 5 * i + 4] = fz_max_;
      }
    }
    for (int r = 0; r < 12; ++r) wt_[6 + r] = rows_[r] > 0.0 ? 0.0 : w_swing_;
  }

  // The nominal tick's whole-body part (LocomotionStack._step_nominal from the MPC forces
  // on): the swing references when a foot swings, the target's rotation, `compute` and the
  // torques clamped to ±tau_clamp; (status, torques or None, seconds of compute, of which
  // the solve's).
  py::tuple tick(const DIn& q_a, const DIn& v_a, const DIn& R_a, const DIn& foot_pos_a,
                 const BIn& stance_a,
                 const DIn& forces_a, const DIn& t_pos_a, const DIn& t_vel_a,
                 const DIn& t_rpy_a, const DIn& t_omega_a, const DIn& phase_a, double duty,
                 double swing_time, const DIn& liftoff_a, const DIn& footholds_a,
                 double base_z, double clearance, double max_apex_below_hip,
                 const DIn& tau_max_a, const DIn& tau_clamp_a) {
    const bool* stance = in(stance_a, 4, "stance");
    const bool all = stance[0] && stance[1] && stance[2] && stance[3];
    alignas(64) double tau[12];
    bool ok = false;
    double seconds = 0.0, solve_s = 0.0;
    const char* status = tick_raw(
        in(q_a, NV + 1, "q"), in(v_a, NV, "v"), in(R_a, 9, "R"), in(foot_pos_a, 12, "foot_pos"),
        stance, in(forces_a, 12, "forces"), in(t_pos_a, 3, "target pos"),
        in(t_vel_a, 3, "target vel"), in(t_rpy_a, 3, "target rpy"),
        in(t_omega_a, 3, "target omega"), all ? nullptr : in(phase_a, 4, "phase"), duty,
        swing_time, all ? nullptr : in(liftoff_a, 12, "liftoff"),
        all ? nullptr : in(footholds_a, 12, "footholds"), base_z, clearance,
        max_apex_below_hip, in(tau_max_a, 12, "tau_max"), in(tau_clamp_a, 12, "tau_clamp"),
        tau, &ok, &seconds, &solve_s);
    py::object out = py::none();
    if (ok) {
      py::array_t<double> tau_a(12);
      std::copy(tau, tau + 12, tau_a.mutable_data());
      out = tau_a;
    }
    return py::make_tuple(py::str(status), out, seconds, solve_s);
  }

  // `tick` on raw buffers (phase, liftoff and footholds are read only when a foot swings):
  // its status; *ok and the clamped torques in tau_out when the solve gave finite ones.
  const char* tick_raw(const double* q, const double* v, const double* R,
                       const double* foot_pos, const bool* stance, const double* forces,
                       const double* t_pos, const double* t_vel, const double* t_rpy,
                       const double* t_omega, const double* phase, double duty,
                       double swing_time, const double* liftoff, const double* footholds,
                       double base_z, double clearance, double max_apex_below_hip,
                       const double* tau_max, const double* tau_clamp, double* tau_out,
                       bool* ok, double* seconds, double* solve_s) {
    alignas(64) double pos[12], vel[12], acc[12], Rref[9];
    const bool all = stance[0] && stance[1] && stance[2] && stance[3];
    if (all) {
      std::fill(pos, pos + 12, 0.0);
      std::fill(vel, vel + 12, 0.0);
      std::fill(acc, acc + 12, 0.0);
    } else {
      swing_refs(phase, duty, swing_time, liftoff, footholds, base_z, clearance,
                 max_apex_below_hip, pos, vel, acc);
    }
    rot_from_rpy(t_rpy, Rref);
    const auto t0 = std::chrono::steady_clock::now();
    terms_raw(q, v);
    pattern_raw(stance);
    const double zero3[3] = {0.0, 0.0, 0.0};
    assemble_raw(v, q, tau_max, Rref, R, zero3, t_pos, t_vel, zero3, t_omega, acc, pos,
                 foot_pos, vel, forces);
    alignas(64) double x[NX], tau[12];
    bool have_tau = false;
    *solve_s = 0.0;
    const char* status = solve_raw(x, tau, &have_tau, solve_s);
    *seconds = seconds_since(t0);
    // LocomotionStack: out.ok and math.isfinite(out.tau.sum()), then
    // np.minimum(np.maximum(tau, -tau_max), tau_max)
    *ok = have_tau && std::isfinite(pairwise_sum12(tau));
    if (*ok) {
      for (int k = 0; k < 12; ++k) {
        const double lo = -tau_clamp[k];
        const double a = (tau[k] != tau[k] || tau[k] > lo) ? tau[k] : lo;  // np.maximum
        tau_out[k] = (a != a || a < tau_clamp[k]) ? a : tau_clamp[k];     // np.minimum
      }
    }
    return status;
  }

  // ActuatorFaultDetector's buffers and thresholds (controllers.fault_detect): `record` and
  // `residual` below are its compiled _record and observe's arithmetic.
  void bind_detector(py::array v_, py::array Mj, py::array hj, py::array JjT, py::array tau,
                     py::array free, py::array q_lo, py::array q_hi, py::array max_abs,
                     double dt, double r_min) {
    det_v_ = bound(v_, NV, "v_");
    det_Mj_ = bound(Mj, 12 * NV, "Mj");
    det_hj_ = bound(hj, 12, "hj");
    det_JjT_ = bound(JjT, 144, "JjT");
    det_tau_ = bound(tau, 12, "tau_");
    if (!(free.dtype().is(py::dtype::of<bool>()) && (free.flags() & py::array::c_style) &&
          free.size() == 12 && free.writeable())) {
      throw std::invalid_argument("free: not a writeable C-contiguous bool array of 12");
    }
    det_free_ = static_cast<bool*>(free.request().ptr);
    det_q_lo_ = bound(q_lo, 12, "q_lo");
    det_q_hi_ = bound(q_hi, 12, "q_hi");
    det_max_abs_ = bound(max_abs, 12, "max_abs");
    keep_det_ = {v_, Mj, hj, JjT, tau, free, q_lo, q_hi, max_abs};
    det_dt_ = dt;
    det_r_min_ = r_min;
  }

  // fault_detect._record with this tick's model terms (those of the last `compute`: M's
  // joint rows, the joint bias + damping, the feet's joint-column Jacobian transposed).
  void record(const DIn& v_a, const DIn& tau_a, const DIn& q_a) {
    if (det_v_ == nullptr) throw std::runtime_error("bind_detector was not called");
    record_raw(in(v_a, NV, "v"), in(tau_a, 12, "tau"), in(q_a, 12, "q"));
  }

  void record_raw(const double* v, const double* tau, const double* q) {
    for (int c = 0; c < NV; ++c) det_v_[c] = v[c];
    for (int r = 0; r < 12; ++r) {
      for (int c = 0; c < NV; ++c) det_Mj_[r * NV + c] = d_->M(J0 + r, c);
      det_hj_[r] = d_->nle[J0 + r] + damping_[r] * v[J0 + r];
      det_tau_[r] = tau[r];
      for (int c = 0; c < 12; ++c) det_JjT_[r * 12 + c] = Jt_[(6 + c) * NV + J0 + r];
      det_free_[r] = q[r] > det_q_lo_[r] && q[r] < det_q_hi_[r];
    }
  }

  bool detector_bound() const { return det_v_ != nullptr; }

  // ActuatorFaultDetector.observe's residual of the recorded tick from the velocity that
  // followed it: (r, any |r| > r_min), the running max of |r| updated in place.
  py::tuple residual(const DIn& v_a, const DIn& foot_force_a) {
    if (det_v_ == nullptr) throw std::runtime_error("bind_detector was not called");
    py::array_t<double> r_a(12);
    const bool big =
        residual_raw(in(v_a, NV, "v"), in(foot_force_a, 12, "foot_force"), r_a.mutable_data());
    return py::make_tuple(r_a, big);
  }

  // `residual` into r (12): whether any |r| > r_min.
  bool residual_raw(const double* v, const double* ff, double* r) {
    alignas(64) double qdd[NV], Mq[12], Jf[12];
    for (int c = 0; c < NV; ++c) qdd[c] = (v[c] - det_v_[c]) / det_dt_;
    gemv_(kRowMajor, kNoTrans, 12, NV, 1.0, det_Mj_, NV, qdd, 1, 0.0, Mq, 1);
    gemv_(kRowMajor, kNoTrans, 12, 12, 1.0, det_JjT_, 12, ff, 1, 0.0, Jf, 1);
    bool big = false;
    for (int k = 0; k < 12; ++k) {
      const double rk = Mq[k] + det_hj_[k] - Jf[k] - det_tau_[k];
      r[k] = rk;
      const double a = std::fabs(rk);
      const double m = a * (det_free_[k] ? 1.0 : 0.0);
      const double cur = det_max_abs_[k];
      if (cur == cur && (m != m || m > cur)) det_max_abs_[k] = m;
      if (a > det_r_min_) big = true;
    }
    return big;
  }

  // The products behind the checks of tests/controllers/test_native.py: numpy's dot for
  // the shapes used above, through the same BLAS calls.
  py::array_t<double> dot_nt(Arr a, Arr b) {  // a (n, k) · b (m, k)ᵀ
    const auto n = a.shape(0), k = a.shape(1), m = b.shape(0);
    py::array_t<double> out({n, m});
    gemm_(kRowMajor, kNoTrans, kTrans, n, m, k, 1.0, a.data(), k, b.data(), k, 0.0,
          out.mutable_data(), m);
    return out;
  }
  py::array_t<double> dot_tn(Arr a, Arr b) {  // a (k, n)ᵀ · b (k, m)
    const auto k = a.shape(0), n = a.shape(1), m = b.shape(1);
    py::array_t<double> out({n, m});
    gemm_(kRowMajor, kTrans, kNoTrans, n, m, k, 1.0, a.data(), n, b.data(), m, 0.0,
          out.mutable_data(), m);
    return out;
  }
  py::array_t<double> dot_mv(Arr a, Arr x, bool trans) {  // a · x or aᵀ · x
    const auto r = a.shape(0), c = a.shape(1);
    py::array_t<double> out(trans ? c : r);
    gemv_(kRowMajor, trans ? kTrans : kNoTrans, r, c, 1.0, a.data(), c, x.data(), 1, 0.0,
          out.mutable_data(), 1);
    return out;
  }

 private:
  py::object model_obj_, data_obj_;  // keep the wrapped objects alive
  pin::Model* m_ = nullptr;
  pin::Data* d_ = nullptr;
  std::array<int, 4> feet_;
  std::array<py::array, 18> keep_;  // the bound buffers, kept alive
  gemm_t gemm_ = nullptr;
  gemv_t gemv_ = nullptr;
  double *Jt_, *dJv_, *A_, *b_, *C_, *lo_, *up_, *hj_, *rt_, *Jw_, *g_, *H_, *Hc_, *JtJw_,
      *wt_, *damping_, *gains_, *q_nom_;
  Eigen::VectorXd a0_;
  pin::Data::Matrix6x J6_;
  daqp_quadprog_t quadprog_ = nullptr;
  double *bu_ = nullptr, *bl_ = nullptr;
  int* sense_ = nullptr;
  std::array<py::array, 4> keep_daqp_;
  DaqpSettings st_{};
  double tol_ = 0.0;
  int iterations_ = 0;
  double rows_[12] = {1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1};
  int key_ = -1;
  double fz_min_ = 0.0, fz_max_ = 0.0, w_swing_ = 0.0;
  double *det_v_ = nullptr, *det_Mj_ = nullptr, *det_hj_ = nullptr, *det_JjT_ = nullptr,
         *det_tau_ = nullptr, *det_q_lo_ = nullptr, *det_q_hi_ = nullptr,
         *det_max_abs_ = nullptr;
  bool* det_free_ = nullptr;
  double det_dt_ = 0.0, det_r_min_ = 0.0;
  std::array<py::array, 9> keep_det_;

  // numpy's add.reduce of 12 contiguous doubles (its pairwise sum: 8 partial sums, then the
  // rest in order)
  static double pairwise_sum12(const double* a) {
    double r[8];
    for (int i = 0; i < 8; ++i) r[i] = a[i];
    double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for (int i = 8; i < 12; ++i) res += a[i];
    return res;
  }

  // HotQP.solve's check of a "solved" x (controllers.hotqp.violation): "nan" for a
  // non-finite x, "infeasible" beyond tol, else "solved".
  const char* check(const double* x) const {
    for (int c = 0; c < NX; ++c) {
      if (!std::isfinite(x[c])) return "nan";
    }
    double worst = 0.0, bmax = 0.0;
    for (int r = 0; r < NE; ++r) {
      double s = 0.0;
      for (int c = 0; c < NX; ++c) s += A_[r * NX + c] * x[c];
      worst = py_max(worst, std::fabs(s - b_[r]));
      bmax = py_max(bmax, std::fabs(b_[r]));
    }
    for (int r = 0; r < NI; ++r) {
      double s = 0.0;
      for (int c = 0; c < NX; ++c) s += C_[r * NX + c] * x[c];
      worst = py_max(py_max(worst, s - up_[r]), lo_[r] - s);
    }
    if (worst != worst) return "nan";
    return worst > tol_ * (1.0 + bmax) ? "infeasible" : "solved";
  }
};


}  // namespace native
