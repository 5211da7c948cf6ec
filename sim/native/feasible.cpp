// bench.feasible's check of one robot state in one compiled call, bit for bit its Python
// (sim/native/README.md says how):
//
// - ProblemBuilder.build for all four legs with the swing feet projected: Pinocchio's joint
//   Jacobians and frame placements on the builder's own Data, Heightfield.ground_at below each
//   foot, the contact points, the legs' Jacobians at them (lp.skew's product and the batched
//   one through numpy's BLAS with the arguments its matmul passes), the torque limits;
// - lp.blocks: the equalities, the friction pyramids (lp.friction_edges) and the joint rows;
// - is_feasible: lp.min_norm_feasible's QP by quadprog's own qpgen2_ on the Fortran-ordered
//   arrays its solve_qp hands it;
// - feasible_margin's ray LPs (lp.ray_extents): DAQP's daqp_quadprog with daqp.solve's
//   problem and settings on the same buffers, shared by the directions as there, and their
//   KKT certificate (lp.certified, its two products as numpy's matmul computes them).
//
// What it does not decide itself it hands back (code PYTHON): a ray DAQP finds infeasible
// or does not solve, an answer the certificate rejects, a non-finite input. The Python path
// then checks the state from the start, so every result is the one it would have given.
#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>

#include "libs.hpp"

namespace native {

namespace pin = pinocchio;

namespace {

constexpr int K = 4;       // contacts: every leg, the swing feet projected onto the ground
constexpr int NF = 3 * K;  // force variables
constexpr int kColMajor = 102;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kDone = 0, kFailed = 1, kPython = 2;  // check's codes

// lp._SKEW_FLAT (3, 9): row j holds the cross-product matrix of e_j, flattened.
constexpr double kSkew[27] = {
    0, 0, 0, 0, 0, -1, 0, 1, 0,   // e_x: [1, 2] = -1, [2, 1] = 1
    0, 0, 1, 0, 0, 0, -1, 0, 0,   // e_y: [0, 2] = 1, [2, 0] = -1
    0, -1, 0, 1, 0, 0, 0, 0, 0};  // e_z: [0, 1] = -1, [1, 0] = 1

class Feasible {
 public:
  // The builder's constants (ProblemBuilder: its model and own data, foot frames, joint
  // columns, foot radius, m g, torque limits), the heightfield (heights (ny, nx), resolution,
  // origin), the margin's directions (n, 2), lp's TOL and R_MAX, the libraries and DAQP's
  // settings (daqp.solve's defaults with lp.EPS_PROX).
  Feasible(py::object model, py::object data, std::array<int, K> frames,
           std::array<int, NF> cols, double radius, double weight, const DIn& limits,
           py::array heights, double resolution, double ox, double oy, const DIn& dirs,
           double tol, double r_max, const std::string& quadprog_library,
           const std::string& daqp_library, const py::dict& settings)
      : model_obj_(model), data_obj_(data), frames_(frames), cols_(cols), radius_(radius),
        weight_(weight), tol_(tol), r_max_(r_max), heights_obj_(heights),
        field_(field_of(heights, ox, oy, resolution)) {
    m_ = &unwrap<pin::Model>(model, "Model");
    d_ = &unwrap<pin::Data>(data, "Data");
    const double* lim = in(limits, NF, "limits");
    std::copy(lim, lim + NF, limits_.begin());
    if (dirs.nd != 2 || dirs.dim1 != 2 || dirs.dim0 < 1) {
      throw std::invalid_argument("dirs: (n, 2) expected");
    }
    dirs_.assign(dirs.data, dirs.data + dirs.size);
    qp_.qpgen2 = reinterpret_cast<qpgen2_t>(loaded_symbol(quadprog_library, "qpgen2_"));
    daqp_ = reinterpret_cast<daqp_quadprog_t>(loaded_symbol(daqp_library, "daqp_quadprog"));
    st_ = daqp_settings(settings);
    gemm_ = blas().gemm;
    gemv_ = blas().gemv;
    q_.setZero(m_->nq);
  }

  // FeasibleRegionObserver's check of a state: (code, feasible, margin); code kDone (the
  // result), kFailed (an LP failed numerically: is_feasible gave None) or kPython.
  py::tuple check(const DIn& q_a, const DIn& feet_a, const BIn& contact_a, const DIn& com_a,
                  const DIn& mu_a, const DIn& cap_a, bool with_margin) {
    const double* q = in(q_a, m_->nq, "q");
    const double* feet = in(feet_a, NF, "feet");
    const bool* contact = in(contact_a, K, "contact");
    if (com_a.size < 2) throw std::invalid_argument("com: at least (x, y)");
    const double* com = com_a.data;
    const double* mu = in(mu_a, K, "mu");
    const double* cap = in(cap_a, NF, "capacity");
    if (!(all_finite(com, 2) && all_finite(q, m_->nq) && all_finite(feet, NF))) {
      return result(kPython, false, kNaN);
    }
    build(q, feet, contact, mu, cap);
    blocks(com[0], com[1]);
    if (!with_margin) {
      const int ierr = min_norm();
      if (ierr == 1) return result(kDone, false, kNaN);  // "inconsistent": infeasible
      if (ierr != 0) return result(kFailed, false, kNaN);
      return result(kDone, true, kNaN);
    }
    double margin = 0.0;
    if (!rays(&margin)) return result(kPython, false, kNaN);
    return result(kDone, true, margin);
  }

 private:
  static py::tuple result(int code, bool feasible, double margin) {
    return py::make_tuple(code, feasible, margin);
  }

  // lp.skew of r (K, 3) into s (K, 3, 3): r @ _SKEW_FLAT as numpy's matmul calls dgemm.
  void skew(const double* r, double* s) const {
    gemm_(kRowMajor, kNoTrans, kNoTrans, K, 9, 3, 1.0, r, 3, kSkew, 9, 0.0, s, 9);
  }

  // ProblemBuilder.build(state, all legs, mu, capacity, project_swing=True).
  void build(const double* q, const double* feet, const bool* contact, const double* mu,
             const double* cap) {
    pin::Model& m = *m_;
    pin::Data& d = *d_;
    for (int i = 0; i < m.nq; ++i) q_[i] = q[i];
    pin::computeJointJacobians(m, d, q_);
    pin::updateFramePlacements(m, d);
    alignas(64) double j6[K * 2 * 9];  // (K, 2, 3, 3): linear rows, then angular rows
    for (int i = 0; i < K; ++i) {
      double g[4];
      field_.ground(feet[3 * i], feet[3 * i + 1], g);
      for (int c = 0; c < 3; ++c) normals_[3 * i + c] = g[c];
      if (contact[i]) {
        const auto& o = d.oMf[frames_[i]].translation();
        for (int c = 0; c < 3; ++c) points_[3 * i + c] = o[c] - radius_ * g[c];
      } else {  // projected: on the ground below the foot
        points_[3 * i] = feet[3 * i];
        points_[3 * i + 1] = feet[3 * i + 1];
        points_[3 * i + 2] = g[3];
      }
      for (int a = 0; a < 2; ++a) {
        for (int r = 0; r < 3; ++r) {
          for (int c = 0; c < 3; ++c) j6[(i * 2 + a) * 9 + 3 * r + c] = d.J(3 * a + r, cols_[3 * i + c]);
        }
      }
    }
    // jac = j6[:, 0] - skew(at) @ j6[:, 1] (the batched matmul: one dgemm per leg)
    alignas(64) double s[K * 9], p[K * 9];
    skew(points_, s);
    for (int i = 0; i < K; ++i) {
      gemm_(kRowMajor, kNoTrans, kNoTrans, 3, 3, 3, 1.0, s + 9 * i, 3, j6 + (i * 2 + 1) * 9, 3,
            0.0, p + 9 * i, 3);
    }
    for (int i = 0; i < K; ++i) {
      for (int e = 0; e < 9; ++e) jac_[9 * i + e] = j6[i * 2 * 9 + e] - p[9 * i + e];
    }
    for (int e = 0; e < NF; ++e) {
      torque_[e] = std::isinf(cap[e]) ? kInf : limits_[e] * cap[e];
    }
    for (int i = 0; i < K; ++i) mu_[i] = mu[i];
  }

  // lp.friction_edges of contact i into rows (4, 3).
  void friction_edges(int i, double* rows) const {
    const double x = normals_[3 * i], y = normals_[3 * i + 1], z = normals_[3 * i + 2];
    const double mu = mu_[i];
    double a, b, c;
    if (std::fabs(x) < 0.9) {
      a = 0.0, b = z, c = -y;
    } else {
      a = -z, b = 0.0, c = x;
    }
    const double s = std::sqrt(a * a + b * b + c * c);
    a = a / s, b = b / s, c = c / s;
    const double dd = y * c - z * b, e = z * a - x * c, f = x * b - y * a;
    const double mx = mu * x, my = mu * y, mz = mu * z;
    const double out[12] = {a - mx,  b - my,  c - mz,  -a - mx, -b - my, -c - mz,
                            dd - mx, e - my,  f - mz,  -dd - mx, -e - my, -f - mz};
    std::copy(out, out + 12, rows);
  }

  // lp.blocks(problem, origin): a_eq_ (6, NF), then the kept rows of A_ub and their bounds.
  void blocks(double ox, double oy) {
    alignas(64) double r[NF], s[K * 9];
    for (int i = 0; i < K; ++i) {
      r[3 * i] = points_[3 * i] - ox;
      r[3 * i + 1] = points_[3 * i + 1] - oy;
      r[3 * i + 2] = points_[3 * i + 2] - 0.0;
    }
    skew(r, s);
    for (int row = 0; row < 3; ++row) {
      for (int i = 0; i < K; ++i) {
        for (int c = 0; c < 3; ++c) {
          a_eq_[row * NF + 3 * i + c] = row == c ? 1.0 : 0.0;
          a_eq_[(3 + row) * NF + 3 * i + c] = s[9 * i + 3 * row + c];
        }
      }
    }
    // per contact, rows in the order: 4 pyramid edges, +J0, -J0, +J1, -J1, +J2, -J2 (a joint
    // row pair only where its torque limit is finite)
    m_ub_ = 0;
    a_ub_.assign(static_cast<size_t>(10 * K) * NF, 0.0);
    b_ub_.assign(10 * K, 0.0);
    for (int i = 0; i < K; ++i) {
      double edges[12];
      friction_edges(i, edges);
      for (int e = 0; e < 4; ++e) {
        double* row = &a_ub_[static_cast<size_t>(m_ub_) * NF];
        for (int c = 0; c < 3; ++c) row[3 * i + c] = edges[3 * e + c];
        b_ub_[m_ub_++] = 0.0;
      }
      for (int c = 0; c < 3; ++c) {
        const double limit = torque_[3 * i + c];
        if (!std::isfinite(limit)) continue;
        for (int sign = 0; sign < 2; ++sign) {
          double* row = &a_ub_[static_cast<size_t>(m_ub_) * NF];
          for (int rr = 0; rr < 3; ++rr) {
            const double v = jac_[9 * i + 3 * rr + c];  // jt[i][c][rr] = jac[i][rr][c]
            row[3 * i + rr] = sign == 0 ? v : -v;
          }
          b_ub_[m_ub_++] = limit;
        }
      }
    }
  }

  // lp.min_norm_feasible's quadprog.solve_qp(I, 0, [A_eq.T, -A_ub.T], [rhs, -b_ub] / m g, 6):
  // qpgen2_'s error code.
  int min_norm() {
    const int n = NF, m = 6 + m_ub_;
    const double scale = 1.0 / weight_;
    G_.assign(static_cast<size_t>(n) * n, 0.0);
    for (int i = 0; i < n; ++i) G_[i * n + i] = 1.0;
    a_.assign(n, 0.0);
    C_.resize(static_cast<size_t>(m) * n);  // Fortran order: column j is constraint j
    for (int j = 0; j < 6; ++j) {
      for (int c = 0; c < n; ++c) C_[j * n + c] = a_eq_[j * NF + c];
    }
    for (int j = 0; j < m_ub_; ++j) {
      for (int c = 0; c < n; ++c) C_[(6 + j) * n + c] = -a_ub_[static_cast<size_t>(j) * NF + c];
    }
    b_.resize(m);
    const double rhs[6] = {0.0, 0.0, weight_, 0.0, 0.0, 0.0};
    for (int j = 0; j < 6; ++j) b_[j] = rhs[j] * scale;
    for (int j = 0; j < m_ub_; ++j) b_[6 + j] = -b_ub_[j] * scale;
    return qp_.solve(G_.data(), a_.data(), n, C_.data(), b_.data(), m, 6);
  }

  // lp.ray_extents(problem, com, dirs, stop_infeasible=True) where every ray is solved by
  // DAQP and certified: true and the least extent in *margin; false: the Python path decides.
  bool rays(double* margin) {
    const int nd = static_cast<int>(dirs_.size() / 2);
    const int m = 6 + m_ub_, rows = 1 + m, n = 1 + NF;
    // lp.scaled_lp(..., 1, [-1, 0...]) and lp.daqp_form: H = 0, bounds [s; rows], sense
    cost_.assign(n, 0.0);
    cost_[0] = -1.0;
    H_.assign(static_cast<size_t>(n) * n, 0.0);
    upper_.resize(rows);
    lower_.resize(rows);
    sense_.assign(rows, 0);
    upper_[0] = r_max_;
    lower_[0] = 0.0;
    const double eq[6] = {0.0, 0.0, 1.0, 0.0, 0.0, 0.0};
    for (int j = 0; j < 6; ++j) {
      upper_[1 + j] = eq[j];
      lower_[1 + j] = eq[j];
      sense_[1 + j] = 5;
    }
    for (int j = 0; j < m_ub_; ++j) {
      upper_[7 + j] = b_ub_[j] / weight_;
      lower_[7 + j] = -kInf;
    }
    // a_full (nd, rows, n): the s bound row, then [step column | A_eq; 0 | A_ub]
    const size_t per = static_cast<size_t>(rows) * n;
    a_full_.assign(per * nd, 0.0);
    for (int k = 0; k < nd; ++k) {
      double* a = &a_full_[per * k];
      a[0] = 1.0;
      for (int j = 0; j < 6; ++j) {
        for (int c = 0; c < NF; ++c) a[(1 + j) * n + 1 + c] = a_eq_[j * NF + c];
      }
      for (int j = 0; j < m_ub_; ++j) {
        for (int c = 0; c < NF; ++c) {
          a[(7 + j) * n + 1 + c] = a_ub_[static_cast<size_t>(j) * NF + c];
        }
      }
      a[(1 + 3) * n] = -dirs_[2 * k + 1];
      a[(1 + 4) * n] = dirs_[2 * k];
    }
    xs_.assign(static_cast<size_t>(nd) * n, 0.0);
    lams_.assign(static_cast<size_t>(nd) * rows, 0.0);
    for (int k = 0; k < nd; ++k) {
      DaqpProblem qp{n,       rows,          1,           H_.data(),     cost_.data(),
                     &a_full_[per * k + n],  upper_.data(), lower_.data(), sense_.data(),
                     nullptr, 0,             0};
      DaqpResult res{&xs_[static_cast<size_t>(k) * n], &lams_[static_cast<size_t>(k) * rows],
                     0.0, 0.0, 0, 0, 0, 0.0, 0.0};
      DaqpSettings st = st_;
      daqp_(&res, &qp, &st);
      if (res.exitflag != 1) return false;
    }
    // lp.certified on every ray, then the least extent (np.min: a NaN propagates)
    vals_.resize(rows);
    grad_.resize(n);
    double least = 0.0;
    for (int k = 0; k < nd; ++k) {
      const double* a = &a_full_[per * k];
      const double* x = &xs_[static_cast<size_t>(k) * n];
      const double* lam = &lams_[static_cast<size_t>(k) * rows];
      gemv_(kColMajor, kTrans, n, rows, 1.0, a, n, x, 1, 0.0, vals_.data(), 1);
      gemv_(kRowMajor, kTrans, rows, n, 1.0, a, n, lam, 1, 0.0, grad_.data(), 1);
      for (int j = 0; j < rows; ++j) {
        const double v = vals_[j], lo = lower_[j], up = upper_[j], l = lam[j];
        const bool ok = v >= lo - tol_ && v <= up + tol_ && (l <= tol_ || v >= up - tol_) &&
                        (l >= -tol_ || v <= lo + tol_);
        if (!ok) return false;
      }
      for (int c = 0; c < n; ++c) {
        if (!(std::fabs(grad_[c] + cost_[c]) <= tol_)) return false;
      }
      const double r = x[0];
      if (k == 0 || (!std::isnan(least) && (std::isnan(r) || r < least))) least = r;
    }
    *margin = least;
    return true;
  }

  py::object model_obj_, data_obj_;
  pin::Model* m_ = nullptr;
  pin::Data* d_ = nullptr;
  std::array<int, K> frames_;
  std::array<int, NF> cols_;
  std::array<double, NF> limits_{};
  double radius_, weight_, tol_, r_max_;
  py::array heights_obj_;
  Field field_;
  std::vector<double> dirs_;
  Quadprog qp_;
  daqp_quadprog_t daqp_ = nullptr;
  DaqpSettings st_{};
  gemm_t gemm_ = nullptr;
  gemv_t gemv_ = nullptr;
  Eigen::VectorXd q_;
  // the problem of the last build (StaticProblem's arrays) and its blocks
  double points_[NF], normals_[NF], jac_[K * 9], torque_[NF], mu_[K];
  double a_eq_[6 * NF];
  std::vector<double> a_ub_, b_ub_;
  int m_ub_ = 0;
  // quadprog's and DAQP's arrays
  std::vector<double> G_, a_, C_, b_;
  std::vector<double> cost_, H_, upper_, lower_, a_full_, xs_, lams_, vals_, grad_;
  std::vector<int> sense_;
};

}  // namespace

void bind_feasible(py::module_& mod) {
  py::class_<Feasible>(mod, "Feasible")
      .def(py::init<py::object, py::object, std::array<int, K>, std::array<int, NF>, double,
                    double, const DIn&, py::array, double, double, double, const DIn&, double,
                    double, const std::string&, const std::string&, const py::dict&>())
      .def("check", &Feasible::check);
}

}  // namespace native
