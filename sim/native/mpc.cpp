// controllers.mpc.ConvexMPC's condensed QP, its quadprog solve and its prediction in one
// compiled call, bit for bit the Python path (sim/native/README.md): numpy's BLAS with the
// arguments numpy's matmul passes it for each product, the element-wise operations in
// numpy's order, quadprog's own qpgen2_ (in the quadprog module's library) on the arrays its
// solve_qp hands it, and controllers.qp.QPBackend.solve's checks of the data and the result.

#include <chrono>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "libs.hpp"

namespace native {
namespace {

constexpr int kColMajor = 102;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

class Mpc {
 public:
  // The constants of ConvexMPC (its _q, _L, _U, _t, _half_t2, _inertia_inv) and of the
  // quadprog backend (QPBackend.feasibility_tol, the library with qpgen2_).
  Mpc(int horizon, double dt, double mass, py::array q, py::array L, py::array U, py::array t,
      py::array half_t2, py::array inertia_inv, double feasibility_tol,
      const std::string& quadprog_library)
      : N_(horizon), dt_(dt), m_(mass), tol_(feasibility_tol) {
    if (N_ < 2) throw std::invalid_argument("Mpc: horizon >= 2 expected");
    copy(q, 12, q_, "q");
    copy(L, N_ * N_, L_, "L");
    copy(U, N_ * N_, U_, "U");
    copy(t, N_ + 1, t_, "t");
    copy(half_t2, N_, half_t2_, "half_t2");
    copy(inertia_inv, 9, Iinv_, "inertia_inv");
    qp_.qpgen2 = reinterpret_cast<qpgen2_t>(loaded_symbol(quadprog_library, "qpgen2_"));
    gemm_ = blas().gemm;
    gemv_ = blas().gemv;
  }

  // ConvexMPC.solve after its input checks, the contact pattern and the linearisation yaw
  // (x0 (13,) with −g last, x_ref (N, 12 | 13), feet (N, 4, 3), the _Pattern's arrays):
  // (status, iterations, H, g, forces (N, 4, 3), states_pred (N, 13), build_s, solve_s).
  py::tuple solve(const Arr& x_a, const Arr& xr_a, const Arr& feet_a, double yaw,
                  const py::array_t<int64_t, py::array::c_style | py::array::forcecast>& pairs_a,
                  const py::array_t<int64_t, py::array::c_style | py::array::forcecast>& step_a,
                  const py::array_t<int64_t, py::array::c_style | py::array::forcecast>& cols_a,
                  const Arr& tables_a, const Arr& C_a, const Arr& u_a, py::object g_force_obj) {
    const auto t0 = std::chrono::steady_clock::now();
    const int N = N_;
    const double* x = in(x_a, 13, "x0");
    if (xr_a.ndim() != 2 || xr_a.shape(0) != N || (xr_a.shape(1) != 12 && xr_a.shape(1) != 13)) {
      throw std::invalid_argument("x_ref: wrong shape");
    }
    const int xw = static_cast<int>(xr_a.shape(1));
    const double* xr = xr_a.data();
    const double* feet = in(feet_a, N * 12, "feet");
    const int ns = static_cast<int>(pairs_a.size());
    const int n = 3 * ns;
    if (step_a.size() != ns || cols_a.size() != n) throw std::invalid_argument("pattern sizes");
    const int64_t* pairs = pairs_a.data();
    const int64_t* step = step_a.data();
    const int64_t* cols = cols_a.data();
    const double* tables = in(tables_a, 3 * n * n, "tables");
    const double* C = in(C_a, 6 * ns * n, "C");
    const double* u = in(u_a, 6 * ns, "u");
    const double* g_force = nullptr;
    Arr gf;
    if (!g_force_obj.is_none()) {
      gf = g_force_obj.cast<Arr>();
      g_force = in(gf, n, "g_force");
    }

    // Rz, I_w⁻¹ = Rz @ I⁻¹ @ Rz.T (two matmuls; Rz.T is Rz read transposed)
    const double c = std::cos(yaw), s = std::sin(yaw);
    const double Rz[9] = {c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0};
    double T[9], Iw[9];
    gemm_(kRowMajor, kNoTrans, kNoTrans, 3, 3, 3, 1.0, Rz, 3, Iinv_.data(), 3, 0.0, T, 3);
    gemm_(kRowMajor, kNoTrans, kTrans, 3, 3, 3, 1.0, T, 3, Rz, 3, 0.0, Iw, 3);

    // lever arms r = foot − COM at the start of the step; M = I_w⁻¹ [r]×, K = Rz.T @ M
    M_.assign(9 * ns, 0.0);
    K_.assign(9 * ns, 0.0);
    for (int p = 0; p < ns; ++p) {
      const int k = static_cast<int>(step[p]);
      const double* com = k == 0 ? x + 3 : xr + (k - 1) * xw + 3;
      const double* foot = feet + 3 * pairs[p];
      const double r0 = foot[0] - com[0], r1 = foot[1] - com[1], r2 = foot[2] - com[2];
      const double skew[9] = {0.0, -r2, r1, r2, 0.0, -r0, -r1, r0, 0.0};
      gemm_(kRowMajor, kNoTrans, kNoTrans, 3, 3, 3, 1.0, Iw, 3, skew, 3, 0.0, &M_[9 * p], 3);
      gemm_(kRowMajor, kTrans, kNoTrans, 3, 3, 3, 1.0, Rz, 3, &M_[9 * p], 3, 0.0, &K_[9 * p], 3);
    }
    // Kst / Mst (3, n) and their weighted copies q_rot * Kst, q_ang * Mst
    Kst_.resize(3 * n);
    Mst_.resize(3 * n);
    Kq_.resize(3 * n);
    Mq_.resize(3 * n);
    for (int p = 0; p < ns; ++p) {
      for (int a = 0; a < 3; ++a) {
        for (int b = 0; b < 3; ++b) {
          const int j = a * n + 3 * p + b;
          Kst_[j] = K_[9 * p + 3 * a + b];
          Mst_[j] = M_[9 * p + 3 * a + b];
          Kq_[j] = q_[a] * Kst_[j];
          Mq_[j] = q_[6 + a] * Mst_[j];
        }
      }
    }
    py::array_t<double> H_a({n, n});
    double* H = H_a.mutable_data();
    P_.resize(static_cast<size_t>(n) * n);
    if (n > 0) {
      gemm_(kRowMajor, kTrans, kNoTrans, n, n, 3, 1.0, Kst_.data(), n, Kq_.data(), n, 0.0, H, n);
      gemm_(kRowMajor, kTrans, kNoTrans, n, n, 3, 1.0, Mst_.data(), n, Mq_.data(), n, 0.0,
            P_.data(), n);
    }
    const double* tab0 = tables;
    const double* tab1 = tables + n * n;
    const double* tab2 = tables + 2 * n * n;
    for (int i = 0; i < n * n; ++i) {
      double h = tab0[i] * H[i];
      h += tab1[i] * P_[i];
      h += tab2[i];
      H[i] = h;
    }

    // free response A_d^(k+1) x0 and the weighted error (free − x_ref) * q
    double d1[13] = {0.0};
    gemv_(kRowMajor, kTrans, 3, 3, 1.0, Rz, 3, x + 6, 1, 0.0, d1, 1);
    d1[3] = x[9];
    d1[4] = x[10];
    d1[5] = x[11];
    d1[11] = x[12];
    free_.resize(13 * N);
    err_.resize(12 * N);
    for (int k = 0; k < N; ++k) {
      double* f = &free_[13 * k];
      for (int i = 0; i < 13; ++i) f[i] = x[i] + t_[k + 1] * d1[i];
      f[5] += half_t2_[k] * x[12];
      for (int i = 0; i < 12; ++i) err_[12 * k + i] = (f[i] - xr[k * xw + i]) * q_[i];
    }
    wl_.resize(6 * N);  // L @ err[:, 0:6], U @ err[:, 6:12]
    wf_.resize(6 * N);
    double* wl = wl_.data();
    double* wf = wf_.data();
    gemm_(kRowMajor, kNoTrans, kNoTrans, N, 6, N, 1.0, L_.data(), N, err_.data(), 12, 0.0, wl, 6);
    gemm_(kRowMajor, kNoTrans, kNoTrans, N, 6, N, 1.0, U_.data(), N, err_.data() + 6, 12, 0.0,
          wf, 6);

    // g: einsum("pcd,pc->pd", KM, w_rot) (c in order), + the position / velocity part
    py::array_t<double> g_a(n);
    double* g = g_a.mutable_data();
    const double s_rot = 2.0 * dt_ * dt_, s_ang = 2.0 * dt_;
    const double s_pos = 2.0 * dt_ * dt_ / m_, s_vel = 2.0 * dt_ / m_;
    for (int p = 0; p < ns; ++p) {
      const double* wlk = wl + 6 * step[p];
      const double* wfk = wf + 6 * step[p];
      const double w[6] = {wlk[0], wlk[1], wlk[2], wfk[0], wfk[1], wfk[2]};
      for (int d = 0; d < 3; ++d) {
        double acc = 0.0;
        for (int a = 0; a < 3; ++a) acc += (s_rot * K_[9 * p + 3 * a + d]) * w[a];
        for (int a = 0; a < 3; ++a) acc += (s_ang * M_[9 * p + 3 * a + d]) * w[3 + a];
        acc += s_pos * wlk[3 + d] + s_vel * wfk[3 + d];
        g[3 * p + d] = acc;
      }
    }
    if (g_force != nullptr) {
      for (int i = 0; i < n; ++i) g[i] += g_force[i];
    }
    const double build_s = seconds_since(t0);

    // the QP (QPBackend.solve with QuadprogBackend._solve) and the prediction
    const auto t1 = std::chrono::steady_clock::now();
    py::array_t<double> forces_a({N, 4, 3});
    py::array_t<double> pred_a({N, 13});
    double* forces = forces_a.mutable_data();
    double* pred = pred_a.mutable_data();
    for (int i = 0; i < N * 12; ++i) forces[i] = 0.0;
    const char* status = "solved";
    int iterations = 0;
    if (n == 0) {  // nothing in stance over the horizon: the free response, nothing solved
      for (int i = 0; i < 13 * N; ++i) pred[i] = free_[i];
      return py::make_tuple(status, 0, H_a, g_a, forces_a, pred_a, build_s, 0.0);
    }
    status = precheck(H, g, C, n, 6 * ns);
    if (status == nullptr) {
      status = quadprog(H, g, C, u, n, 6 * ns, &iterations);
    }
    const double solve_s = seconds_since(t1);
    if (std::string(status) == "solved") {
      for (int j = 0; j < n; ++j) forces[cols[j]] = qp_.x[j];
      predict(ns, step, Rz, pred);
    } else {
      for (int i = 0; i < 13 * N; ++i) pred[i] = kNaN;
    }
    return py::make_tuple(status, iterations, H_a, g_a, forces_a, pred_a, build_s, solve_s);
  }

 private:
  static void copy(const py::array& a, int size, std::vector<double>& out, const char* name) {
    Arr arr = a.cast<Arr>();
    const double* p = in(arr, size, name);
    out.assign(p, p + size);
  }

  // QPProblem.precheck for H, g, C (the limits are the MPC's finite constants): "nan" when a
  // sum is not finite (NaN / inf propagate through it), else nullptr.
  static const char* precheck(const double* H, const double* g, const double* C, int n, int m) {
    double sH = 0.0, sg = 0.0, sC = 0.0;
    for (int i = 0; i < n * n; ++i) sH += H[i];
    for (int i = 0; i < n; ++i) sg += g[i];
    for (int i = 0; i < m * n; ++i) sC += C[i];
    if (!std::isfinite(sH) || !std::isfinite(sg) || !std::isfinite(sC)) return "nan";
    return nullptr;
  }

  // quadprog.solve_qp(H, -g, -C.T, -u, 0) as QuadprogBackend passes it (solve_qp copies G and
  // C into Fortran order: H read transposed, -C.T's columns are -C's rows), then
  // QPBackend.solve's checks: a non-finite x is "nan", a violation beyond
  // tol (1 + max |u|) is "error".
  const char* quadprog(const double* H, const double* g, const double* C, const double* u,
                       int n, int m, int* iterations) {
    G_.resize(static_cast<size_t>(n) * n);
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n; ++j) G_[i + j * n] = H[i * n + j];
    }
    a_.resize(n);
    for (int i = 0; i < n; ++i) a_[i] = -g[i];
    Cq_.resize(static_cast<size_t>(m) * n);
    for (int i = 0; i < m * n; ++i) Cq_[i] = -C[i];
    b_.resize(m);
    for (int i = 0; i < m; ++i) b_[i] = -u[i];
    const int ierr = qp_.solve(G_.data(), a_.data(), n, Cq_.data(), b_.data(), m, 0);
    if (ierr == 1) return "infeasible";  // "constraints are inconsistent, no solution"
    if (ierr == 2) return "error";       // "matrix G is not positive definite"
    *iterations = qp_.iterations;
    for (int i = 0; i < n; ++i) {
      if (!std::isfinite(qp_.x[i])) return "nan";
    }
    Cx_.resize(m);
    gemv_(kColMajor, kTrans, n, m, 1.0, C, n, qp_.x.data(), 1, 0.0, Cx_.data(), 1);
    double viol = 0.0, scale = 0.0;
    for (int i = 0; i < m; ++i) {
      const double v = Cx_[i] - u[i];
      if (v > viol) viol = v;
      const double a = std::fabs(u[i]);
      if (a > scale) scale = a;
    }
    if (viol > tol_ * (1.0 + scale)) return "error";
    return "solved";
  }

  // ConvexMPC.predict: torques M f (element-wise, d in order), their sums per step in the
  // order of the foot-steps (np.add.at), then the four products.
  void predict(int ns, const int64_t* step, const double* Rz, double* pred) {
    const int N = N_;
    std::vector<double>& tau = tau_;
    std::vector<double>& force = force_;
    tau.assign(3 * N, 0.0);
    force.assign(3 * N, 0.0);
    for (int p = 0; p < ns; ++p) {
      const double* f = &qp_.x[3 * p];
      const double* Mp = &M_[9 * p];
      const int k = static_cast<int>(step[p]);
      for (int c = 0; c < 3; ++c) {
        const double torque = Mp[3 * c] * f[0] + Mp[3 * c + 1] * f[1] + Mp[3 * c + 2] * f[2];
        tau[3 * k + c] += torque;
      }
      for (int c = 0; c < 3; ++c) force[3 * k + c] += f[c];
    }
    std::vector<double> y1(3 * N), y2(3 * N), y3(3 * N), y4(3 * N);
    gemm_(kRowMajor, kTrans, kNoTrans, N, 3, N, 1.0, L_.data(), N, tau.data(), 3, 0.0,
          y1.data(), 3);
    for (int i = 0; i < 3 * N; ++i) y1[i] = dt_ * dt_ * y1[i];  // ((dt dt) * (L.T @ tau)) @ Rz
    gemm_(kRowMajor, kNoTrans, kNoTrans, N, 3, 3, 1.0, y1.data(), 3, Rz, 3, 0.0, y2.data(), 3);
    gemm_(kRowMajor, kTrans, kNoTrans, N, 3, N, 1.0, L_.data(), N, force.data(), 3, 0.0,
          y1.data(), 3);
    gemm_(kRowMajor, kTrans, kNoTrans, N, 3, N, 1.0, U_.data(), N, tau.data(), 3, 0.0,
          y3.data(), 3);
    gemm_(kRowMajor, kTrans, kNoTrans, N, 3, N, 1.0, U_.data(), N, force.data(), 3, 0.0,
          y4.data(), 3);
    const double s_pos = dt_ * dt_ / m_, s_ang = dt_, s_vel = dt_ / m_;
    for (int i = 0; i < 13 * N; ++i) pred[i] = free_[i];
    for (int k = 0; k < N; ++k) {
      for (int c = 0; c < 3; ++c) {
        pred[13 * k + c] += y2[3 * k + c];
        pred[13 * k + 3 + c] += s_pos * y1[3 * k + c];
        pred[13 * k + 6 + c] += s_ang * y3[3 * k + c];
        pred[13 * k + 9 + c] += s_vel * y4[3 * k + c];
      }
    }
  }

  int N_;
  double dt_, m_, tol_;
  std::vector<double> q_, L_, U_, t_, half_t2_, Iinv_;
  Quadprog qp_;
  gemm_t gemm_ = nullptr;
  gemv_t gemv_ = nullptr;
  std::vector<double> wl_, wf_, M_, K_, Kst_, Mst_, Kq_, Mq_, P_, free_, err_, G_, a_, Cq_, b_, Cx_,
      tau_, force_;
};

}  // namespace

void bind_mpc(py::module_& mod) {
  py::class_<Mpc>(mod, "Mpc")
      .def(py::init<int, double, double, py::array, py::array, py::array, py::array, py::array,
                    py::array, double, const std::string&>())
      .def("solve", &Mpc::solve);
}

}  // namespace native
