// planners.guards.SafetyGuards.apply's foothold guards in one compiled call, bit for bit its
// Python (sim/native/README.md says how): the touchdown frames (libm's cos and sin, which
// numpy's are on a CPU without AVX-512: the Python side checks that before it uses this), the
// side guard, the workspace guard (planners.workspace.LegWorkspace.contains and clamp), the
// clearance guard and the moved footholds' terrain heights. The products are numpy's BLAS
// calls with the arguments its matmul passes; np.hypot is libm's hypot; the support margin
// and the result stay in Python.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include "native.hpp"

namespace native {

namespace {

constexpr int kColMajor = 102;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// numpy's minimum / maximum (a NaN propagates) and where-free clamps
inline double np_min(double a, double b) { return std::isnan(a) || std::isnan(b) ? kNaN : (a < b ? a : b); }
inline double np_max(double a, double b) { return std::isnan(a) || std::isnan(b) ? kNaN : (a > b ? a : b); }

class Guards {
 public:
  // The workspace (LegWorkspace: hip (4, 3), r_min, r_max (4,), z_edges (nb + 1,),
  // box_filled (4, nb, 4)), LEFT, GuardConfig's switches and margins, the heightfield.
  Guards(const DIn& hip, const DIn& r_min, const DIn& r_max, const DIn& z_edges,
         const DIn& box_filled, std::array<bool, 4> left, bool side, bool workspace,
         bool clearance, double side_margin, double reach_margin, double min_clearance,
         py::array heights, double ox, double oy, double res)
      : left_(left), side_(side), workspace_(workspace), clearance_(clearance),
        side_margin_(side_margin), reach_margin_(reach_margin), min_clearance_(min_clearance),
        heights_obj_(heights), field_(field_of(heights, ox, oy, res)) {
    const double* h = in(hip, 12, "hip");
    std::copy(h, h + 12, hip_.begin());
    const double* a = in(r_min, 4, "r_min");
    const double* b = in(r_max, 4, "r_max");
    std::copy(a, a + 4, r_min_.begin());
    std::copy(b, b + 4, r_max_.begin());
    if (z_edges.size < 2) throw std::invalid_argument("z_edges: at least two edges");
    edges_.assign(z_edges.data, z_edges.data + z_edges.size);
    nb_ = static_cast<int>(z_edges.size) - 1;
    const double* box = in(box_filled, 16 * nb_, "box_filled");
    box_.assign(box, box + 16 * nb_);
    gemm_ = blas().gemm;
    gemv_ = blas().gemv;
  }

  // The footholds part of SafetyGuards.apply: (out (4, 3), side clamps, workspace clamps,
  // clearance pushes), or None where an input is not finite (the Python path decides).
  py::object apply(const DIn& pos_a, const DIn& R_a, double yaw, double vx, double vy,
                   double yaw_rate, const DIn& ttd_a, const DIn& footholds_a,
                   const BIn& guarded_a, double foot_radius) {
    const double* pos = in(pos_a, 3, "pos");
    const double* R = in(R_a, 9, "R");
    const double* t = in(ttd_a, 4, "time_to_touchdown");
    const double* f = in(footholds_a, 12, "footholds");
    const bool* guarded = in(guarded_a, 4, "legs");
    if (!(frame_inputs_finite(pos, R, yaw, vx, vy, yaw_rate, t) && all_finite(f, 12))) {
      return py::none();
    }
    py::array_t<double> out_a({4, 3});
    double* out = out_a.mutable_data();
    std::copy(f, f + 12, out);
    bool moved[4] = {false, false, false, false};
    int n_side = 0, n_ws = 0, n_clear = 0;
    if (side_ || workspace_) {
      double base[12], Rtd[36];
      frames(pos, R, yaw, vx, vy, yaw_rate, t, base, Rtd);
      // body = R^T (p - base), per leg the (1, 3) @ (3, 3) matmul: dgemv, transposed
      double body[12];
      for (int i = 0; i < 4; ++i) {
        double d[3];
        for (int c = 0; c < 3; ++c) d[c] = out[3 * i + c] - base[3 * i + c];
        gemv_(kRowMajor, kTrans, 3, 3, 1.0, Rtd + 9 * i, 3, d, 1, 0.0, body + 3 * i, 1);
      }
      if (side_) {
        const double m = side_margin_;
        for (int i = 0; i < 4; ++i) {
          const double y = body[3 * i + 1];
          const bool bad = (left_[i] ? y < m : y > -m) && guarded[i];
          if (bad) {
            body[3 * i + 1] = left_[i] ? m : -m;
            ++n_side;
            moved[i] = true;
          }
        }
      }
      if (workspace_) {
        double rel[12];
        for (int e = 0; e < 12; ++e) rel[e] = body[e] - hip_[e];
        int legs[4], nl = 0;
        for (int i = 0; i < 4; ++i) {
          if (!contains(i, rel + 3 * i, reach_margin_) && guarded[i]) legs[nl++] = i;
        }
        double clamped[12];
        bool changed[4];
        clamp(legs, nl, rel, reach_margin_, clamped, changed);
        for (int n = 0; n < nl; ++n) {
          const int i = legs[n];
          for (int c = 0; c < 3; ++c) body[3 * i + c] = clamped[3 * n + c] + hip_[3 * i + c];
          if (changed[n]) {
            ++n_ws;
            moved[i] = true;
          }
        }
      }
      if (moved[0] || moved[1] || moved[2] || moved[3]) {
        // world = base + R @ body[:, :, None]: the (3, 3) @ (3, 1) matmul's dgemv
        for (int i = 0; i < 4; ++i) {
          double w[3];
          gemv_(kColMajor, kTrans, 3, 3, 1.0, Rtd + 9 * i, 3, body + 3 * i, 1, 0.0, w, 1);
          if (moved[i]) {
            out[3 * i] = base[3 * i] + w[0];
            out[3 * i + 1] = base[3 * i + 1] + w[1];
          }
        }
      }
    }
    if (clearance_) n_clear = push_apart(out, guarded, yaw, moved);
    for (int i = 0; i < 4; ++i) {
      if (moved[i]) out[3 * i + 2] = field_.height(out[3 * i], out[3 * i + 1]) + foot_radius;
    }
    return py::make_tuple(out_a, n_side, n_ws, n_clear);
  }

  // SafetyGuards.feasible(ctx, points (4, K, 3), tol) with the side and / or workspace guard
  // on: (4, K) bool, or None where an input is not finite. `box`, `r2_lo`, `r2_hi`: the
  // workspace shrunk by reach_margin + tol (SafetyGuards._shrunk's arrays), z_bin its bin.
  py::object feasible(const DIn& pos_a, const DIn& R_a, double yaw, double vx, double vy,
                      double yaw_rate, const DIn& ttd_a, const DIn& points_a, double tol,
                      const DIn& box_a, const DIn& r2_lo_a, const DIn& r2_hi_a, double z_bin) {
    const double* pos = in(pos_a, 3, "pos");
    const double* R = in(R_a, 9, "R");
    const double* t = in(ttd_a, 4, "time_to_touchdown");
    if (points_a.nd != 3 || points_a.dim0 != 4 || points_a.size % 12 != 0) {
      throw std::invalid_argument("points: (4, K, 3) expected");
    }
    const int K = static_cast<int>(points_a.dim1);
    const double* pts = points_a.data;
    const double* box = in(box_a, 16 * nb_, "box");
    const double* r2_lo = in(r2_lo_a, 4, "r2_lo");
    const double* r2_hi = in(r2_hi_a, 4, "r2_hi");
    if (!(frame_inputs_finite(pos, R, yaw, vx, vy, yaw_rate, t) &&
          all_finite(pts, points_a.size))) {
      return py::none();
    }
    double base[12], Rtd[36];
    frames(pos, R, yaw, vx, vy, yaw_rate, t, base, Rtd);
    // body = (points - base[:, None, :]) @ R: per leg (K, 3) @ (3, 3) (numpy: dgemm; one row:
    // the vector @ matrix dgemv)
    d_.resize(static_cast<size_t>(12) * K);
    body_.resize(static_cast<size_t>(12) * K);
    for (int i = 0; i < 4; ++i) {
      for (int k = 0; k < K; ++k) {
        for (int c = 0; c < 3; ++c) {
          d_[(i * K + k) * 3 + c] = pts[(i * K + k) * 3 + c] - base[3 * i + c];
        }
      }
      const double* a = &d_[static_cast<size_t>(i) * K * 3];
      double* out = &body_[static_cast<size_t>(i) * K * 3];
      if (K == 1) {
        gemv_(kRowMajor, kTrans, 3, 3, 1.0, Rtd + 9 * i, 3, a, 1, 0.0, out, 1);
      } else {
        gemm_(kRowMajor, kNoTrans, kNoTrans, K, 3, 3, 1.0, a, 3, Rtd + 9 * i, 3, 0.0, out, 3);
      }
    }
    py::array_t<bool> ok_a({4, K});
    bool* ok = ok_a.mutable_data();
    const double inv_bin = 1.0 / z_bin;
    const long k_max = static_cast<long>(edges_.size()) - 2;
    for (int i = 0; i < 4; ++i) {
      const double sign = left_[i] ? 1.0 : -1.0;
      for (int k = 0; k < K; ++k) {
        const double* b = &body_[(static_cast<size_t>(i) * K + k) * 3];
        bool good = true;
        if (side_) good = b[1] * sign >= side_margin_ + tol;
        if (workspace_) {
          const double x = b[0] - hip_[3 * i], y = b[1] - hip_[3 * i + 1];
          const double z = b[2] - hip_[3 * i + 2];
          long kb = static_cast<long>((z - edges_[0]) * inv_bin);  // astype(intp): truncation
          kb = std::min(std::max(kb, 0L), k_max);
          const double* w = box + (static_cast<size_t>(i) * nb_ + kb) * 4;
          const double r2 = x * x + y * y + z * z;
          good = good && x >= w[0] && x <= w[1] && y >= w[2] && y <= w[3];
          good = good && r2 <= r2_hi[i] && r2 >= r2_lo[i];
        }
        ok[i * K + k] = good;
      }
    }
    return ok_a;
  }

 private:
  static bool frame_inputs_finite(const double* pos, const double* R, double yaw, double vx,
                                  double vy, double yaw_rate, const double* t) {
    return all_finite({yaw, vx, vy, yaw_rate}) && all_finite(pos, 3) && all_finite(R, 9) &&
           all_finite(t, 4);
  }

  // SafetyGuards._touchdown_frames: base (4, 3) and rotation (4, 3, 3) at each touchdown.
  void frames(const double* pos, const double* R, double yaw, double vx, double vy,
              double yaw_rate, const double* t, double* base, double* Rtd) const {
    const double c0 = std::cos(yaw), s0 = std::sin(yaw);  // Command.world_velocity
    const double v[3] = {c0 * vx - s0 * vy, s0 * vx + c0 * vy, 0.0};
    double Rz[36] = {};
    for (int i = 0; i < 4; ++i) {
      for (int c = 0; c < 3; ++c) base[3 * i + c] = pos[c] + t[i] * v[c];
      base[3 * i + 2] = pos[2];
      const double a = yaw_rate * t[i];
      const double c = std::cos(a), s = std::sin(a);
      double* r = Rz + 9 * i;
      r[0] = c, r[1] = -s, r[3] = s, r[4] = c, r[8] = 1.0;
    }
    // Rz @ st.R: the broadcast (4, 3, 3) @ (3, 3) matmul, one dgemm per leg
    for (int i = 0; i < 4; ++i) {
      gemm_(kRowMajor, kNoTrans, kNoTrans, 3, 3, 3, 1.0, Rz + 9 * i, 3, R, 3, 0.0, Rtd + 9 * i,
            3);
    }
  }

  // LegWorkspace.bounds: the filled box of leg i's height bin of dz (searchsorted, right).
  const double* bounds(int i, double dz) const {
    const auto it = std::upper_bound(edges_.begin(), edges_.end(), dz);
    long k = static_cast<long>(it - edges_.begin()) - 1;
    k = std::min(std::max(k, 0L), static_cast<long>(nb_ - 1));
    return &box_[(static_cast<size_t>(i) * nb_ + k) * 4];
  }

  // LegWorkspace.contains for one target (tol 1e-9).
  bool contains(int i, const double* rel, double margin) const {
    const double* b = bounds(i, rel[2]);
    const double m = margin - 1e-9;
    const double r = std::sqrt(rel[0] * rel[0] + rel[1] * rel[1] + rel[2] * rel[2]);
    const double mx = 0.5 * (b[0] + b[1]), my = 0.5 * (b[2] + b[3]);
    return rel[0] >= np_min(b[0] + m, mx) && rel[0] <= np_max(b[1] - m, mx) &&
           rel[1] >= np_min(b[2] + m, my) && rel[1] <= np_max(b[3] - m, my) &&
           r <= r_max_[i] - m && r >= r_min_[i] + m;
  }

  // LegWorkspace.clamp of the targets rel (4, 3) of legs[0..n): clamped (n, 3), changed (n,).
  void clamp(const int* legs, int n, const double* rel_all, double margin, double* clamped,
             bool* changed) const {
    bool tiny[4], any_tiny_out = false;
    double rho_lo_of[4];
    for (int k = 0; k < n; ++k) {
      const int i = legs[k];
      const double* rel = rel_all + 3 * i;
      double* out = clamped + 3 * k;
      const double dz = rel[2];
      const double* b = bounds(i, dz);
      double x_lo = b[0] + margin, x_hi = b[1] - margin;
      double y_lo = b[2] + margin, y_hi = b[3] - margin;
      const double mid_x = 0.5 * (b[0] + b[1]), mid_y = 0.5 * (b[2] + b[3]);
      x_lo = np_min(x_lo, mid_x), x_hi = np_max(x_hi, mid_x);
      y_lo = np_min(y_lo, mid_y), y_hi = np_max(y_hi, mid_y);
      out[0] = np_min(np_max(rel[0], x_lo), x_hi);
      out[1] = np_min(np_max(rel[1], y_lo), y_hi);
      out[2] = rel[2];
      const double r_hi = np_max(r_max_[i] - margin, 0.0);
      const double r_lo = r_min_[i] + margin;
      const double rho_hi = std::sqrt(np_max(r_hi * r_hi - dz * dz, 0.0));
      const double rho_lo = std::sqrt(np_max(r_lo * r_lo - dz * dz, 0.0));
      const double rho = std::hypot(out[0], out[1]);
      const double safe = np_max(rho, 1e-12);
      // a target below the reach at any xy keeps its xy (planners.workspace says why)
      const bool reachable = dz * dz < r_hi * r_hi;
      const double scale = (reachable && rho > rho_hi) ? rho_hi / safe
                           : (rho < rho_lo)            ? rho_lo / safe
                                                       : 1.0;
      tiny[k] = rho < 1e-12;
      rho_lo_of[k] = rho_lo;
      any_tiny_out = any_tiny_out || (tiny[k] && rho_lo > 0.0);
      out[0] *= scale;
      out[1] *= scale;
      if (!reachable) {
        out[0] = rel[0];
        out[1] = rel[1];
      }
    }
    for (int k = 0; k < n; ++k) {  // straight under a hip and too close: step out
      if (any_tiny_out && tiny[k]) clamped[3 * k] = rho_lo_of[k];
      const double* rel = rel_all + 3 * legs[k];
      changed[k] = false;
      for (int c = 0; c < 3; ++c) {
        changed[k] = changed[k] || std::fabs(clamped[3 * k + c] - rel[c]) > 1e-12;
      }
    }
  }

  // SafetyGuards._clearance on the xy of out (4, 3), in place: the pushes; moved updated.
  int push_apart(double* out, const bool* guarded, double yaw, bool* moved) const {
    const double d_min = min_clearance_;
    int pairs[6][2], np_ = 0;
    for (int i = 0; i < 4; ++i) {
      for (int j = i + 1; j < 4; ++j) {
        const double dist = std::hypot(out[3 * i] - out[3 * j], out[3 * i + 1] - out[3 * j + 1]);
        if (dist < d_min && (guarded[i] || guarded[j])) {
          pairs[np_][0] = i;
          pairs[np_][1] = j;
          ++np_;
        }
      }
    }
    if (np_ == 0) return 0;
    const double lateral[2] = {-std::sin(yaw), std::cos(yaw)};  // math.sin / math.cos
    for (int k = 0; k < np_; ++k) {
      const int i = pairs[k][0], j = pairs[k][1];
      double* pi = out + 3 * i;
      double* pj = out + 3 * j;
      const double d[2] = {pi[0] - pj[0], pi[1] - pj[1]};
      const double n = std::hypot(d[0], d[1]);
      double u[2];
      if (n < 1e-9) {  // coincident: split along the body y axis, left leg to +y
        const bool plus = left_[i] || !left_[j];
        u[0] = plus ? lateral[0] : -lateral[0];
        u[1] = plus ? lateral[1] : -lateral[1];
      } else {
        u[0] = d[0] / n;
        u[1] = d[1] / n;
      }
      if (guarded[i] && guarded[j]) {
        const double push = 0.5 * (d_min - n);
        for (int c = 0; c < 2; ++c) {
          pi[c] = pi[c] + push * u[c];
          pj[c] = pj[c] - push * u[c];
        }
        moved[i] = moved[j] = true;
      } else if (guarded[i]) {
        for (int c = 0; c < 2; ++c) pi[c] = pi[c] + (d_min - n) * u[c];
        moved[i] = true;
      } else {
        for (int c = 0; c < 2; ++c) pj[c] = pj[c] - (d_min - n) * u[c];
        moved[j] = true;
      }
    }
    return np_;
  }

  std::array<bool, 4> left_;
  bool side_, workspace_, clearance_;
  double side_margin_, reach_margin_, min_clearance_;
  std::array<double, 12> hip_{};
  std::array<double, 4> r_min_{}, r_max_{};
  std::vector<double> edges_, box_;
  int nb_ = 0;
  py::array heights_obj_;
  Field field_;
  gemm_t gemm_ = nullptr;
  gemv_t gemv_ = nullptr;
  std::vector<double> d_, body_;  // feasible's work arrays
};

// libm's cos and sin of a, hypot of (a, b) and atan of b, as the compiled parts call them
// (the Python side compares them with numpy's before it uses the guards, the planners' and
// the body reference's libm paths).
py::tuple libm(const DIn& a, const DIn& b) {
  if (a.size != b.size) throw std::invalid_argument("libm: a and b of one size");
  py::array_t<double> c(a.size), s(a.size), h(a.size), t(a.size);
  for (py::ssize_t i = 0; i < a.size; ++i) {
    c.mutable_data()[i] = std::cos(a.data[i]);
    s.mutable_data()[i] = std::sin(a.data[i]);
    h.mutable_data()[i] = std::hypot(a.data[i], b.data[i]);
    t.mutable_data()[i] = std::atan(b.data[i]);
  }
  return py::make_tuple(c, s, h, t);
}

}  // namespace

void bind_guards(py::module_& mod) {
  mod.def("libm", &libm, "libm's cos(a), sin(a), hypot(a, b), atan(b) as the compiled parts call them.");
  py::class_<Guards>(mod, "Guards")
      .def(py::init<const DIn&, const DIn&, const DIn&, const DIn&, const DIn&,
                    std::array<bool, 4>, bool, bool, bool, double, double, double, py::array,
                    double, double, double>())
      .def("apply", &Guards::apply)
      .def("feasible", &Guards::feasible);
}

}  // namespace native
