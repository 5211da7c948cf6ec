// The planners' nominal footholds in one compiled call each, bit for bit their Python: the
// element-wise arithmetic in its order, libm's cos and sin (numpy's on a CPU where they are
// libm's: the Python side checks, sim.native.libm_is_numpys), np.clip's NaN rule, Python's
// round and max, the terrain lookups.
// - planners.raibert.RaibertPlanner.nominal with planners.base.predicted_hips;
// - planners.quadsdk.QuadSDKPlanner._nominal_xy (hips_under_twist at touchdown and lift-off,
//   their midpoint, the inpainted ground under the base, the capture-point terms) where its
//   stance arc is at most half a circle.
#include <algorithm>
#include <cmath>
#include <limits>

#include "native.hpp"

namespace native {

namespace {

// np.clip(x, lo, hi) of a float: a NaN stays NaN.
inline double np_clip(double x, double lo, double hi) {
  if (std::isnan(x)) return x;
  return x < lo ? lo : (x > hi ? hi : x);
}

class Raibert {
 public:
  Raibert(py::array heights, double ox, double oy, double res)
      : heights_obj_(heights), field_(field_of(heights, ox, oy, res)) {}

  // The footholds (4, 3) of RaibertPlanner.nominal, or None where an input is not finite.
  py::object nominal(const DIn& pos_a, const DIn& vel_a, double yaw, double vx, double vy,
                     double yaw_rate, const DIn& ttd_a, const DIn& hips_a, double stance_time,
                     double k_feedback, double max_offset, double foot_radius) const {
    const double* pos = in(pos_a, 3, "pos");
    const double* vel = in(vel_a, 3, "vel");
    const double* t = in(ttd_a, 4, "time_to_touchdown");
    const double* hips = in(hips_a, 12, "hips_body");
    if (!(all_finite({yaw, vx, vy, yaw_rate, stance_time}) && all_finite(pos, 3) &&
          all_finite(vel, 3) && all_finite(t, 4) && all_finite(hips, 12))) {
      return py::none();
    }
    // Command.world_velocity(yaw)[0:2]
    const double c0 = std::cos(yaw), s0 = std::sin(yaw);
    const double vd[2] = {c0 * vx - s0 * vy, s0 * vx + c0 * vy};
    const double half = 0.5 * stance_time;
    double offset[2];
    for (int c = 0; c < 2; ++c) {
      offset[c] = np_clip(half * vel[c] + k_feedback * (vel[c] - vd[c]), -max_offset, max_offset);
    }
    py::array_t<double> out_a({4, 3});
    double* out = out_a.mutable_data();
    for (int i = 0; i < 4; ++i) {
      // predicted_hips: the base at touchdown plus the hip rotated by the yaw then
      const double yaw_td = yaw + yaw_rate * t[i];
      const double c = std::cos(yaw_td), s = std::sin(yaw_td);
      const double hx = hips[3 * i], hy = hips[3 * i + 1];
      const double bx = pos[0] + t[i] * vd[0], by = pos[1] + t[i] * vd[1];
      const double x = (bx + (c * hx - s * hy)) + offset[0];
      const double y = (by + (s * hx + c * hy)) + offset[1];
      out[3 * i] = x;
      out[3 * i + 1] = y;
      out[3 * i + 2] = field_.height(x, y) + foot_radius;
    }
    return out_a;
  }

 private:
  py::array heights_obj_;
  Field field_;
};

// QuadSDKPlanner._nominal_xy's xy (4, 2) where |yaw_rate| stance_time <= pi, or None where
// an input is not finite; z_inp the map's inpainted heights (ny, nx), its origin, resolution.
class QuadsdkNominal {
 public:
  QuadsdkNominal(py::array z_inp, double ox, double oy, double res, double gravity)
      : z_obj_(z_inp), ox_(ox), oy_(oy), res_(res), g_(gravity) {
    const bool ok = z_inp.dtype().is(py::dtype::of<double>()) && z_inp.ndim() == 2 &&
                    (z_inp.flags() & py::array::c_style);
    if (!ok) throw std::invalid_argument("z_inp: a C-contiguous float64 (ny, nx) array");
    ny_ = z_inp.shape(0);
    nx_ = z_inp.shape(1);
    z_ = static_cast<const double*>(z_inp.data());
  }

  py::object nominal(const DIn& pos_a, const DIn& vel_a, double yaw, double vx, double vy,
                     double w, const DIn& ttd_a, double stance_time, const DIn& hips_a) const {
    const double* pos = in(pos_a, 3, "pos");
    const double* vel = in(vel_a, 3, "vel");
    const double* t0 = in(ttd_a, 4, "time_to_touchdown");
    const double* hips = in(hips_a, 12, "hips_body");
    if (!(all_finite({yaw, vx, vy, w, stance_time}) && all_finite(pos, 3) &&
          all_finite(vel, 3) && all_finite(t0, 4) && all_finite(hips, 12))) {
      return py::none();
    }
    // hips_under_twist at t = [t0, t0 + stance_time] (2, 4), then their midpoint
    const double c = std::cos(yaw), s = std::sin(yaw);  // math.cos / math.sin
    double hx_w[2][4], hy_w[2][4];
    for (int r = 0; r < 2; ++r) {
      for (int i = 0; i < 4; ++i) {
        const double t = r == 0 ? t0[i] : t0[i] + stance_time;
        const double hx = hips[3 * i], hy = hips[3 * i + 1];
        double lx, ly;
        if (w == 0.0) {
          lx = t * vx + hx;
          ly = t * vy + hy;
        } else {
          const double a = w * t;
          const bool small = std::fabs(a) < 1e-9;
          const double a_safe = small ? 1.0 : a;
          const double s_over = small ? 1.0 - a * a / 6.0 : std::sin(a) / a_safe;
          const double c_over = small ? a / 2.0 : (1.0 - std::cos(a)) / a_safe;
          const double dx = t * (s_over * vx - c_over * vy);
          const double dy = t * (c_over * vx + s_over * vy);
          const double ca = std::cos(a), sa = std::sin(a);
          lx = dx + ca * hx - sa * hy;
          ly = dy + sa * hx + ca * hy;
        }
        hx_w[r][i] = pos[0] + c * lx - s * ly;
        hy_w[r][i] = pos[1] + s * lx + c * ly;
      }
    }
    // TraversabilityMap.inpainted_height at the base: the nearest vertex by Python's round
    const double u = (pos[0] - ox_) / res_, v = (pos[1] - oy_) / res_;
    if (!(std::isfinite(u) && std::isfinite(v))) return py::none();
    // round(): half to even, as nearbyint in the default rounding mode; clamped as a float
    // first (an int that large has no cast), the same index
    const double ru = std::nearbyint(u), rv = std::nearbyint(v);
    const double nxm = static_cast<double>(nx_ - 1), nym = static_cast<double>(ny_ - 1);
    const long ii = static_cast<long>(ru < 0.0 ? 0.0 : (ru > nxm ? nxm : ru));
    const long jj = static_cast<long>(rv < 0.0 ? 0.0 : (rv > nym ? nym : rv));
    const double z_ground = z_[jj * nx_ + ii];
    const double h = py_max(pos[2] - z_ground, 0.0);
    const double vr0 = c * vx - s * vy, vr1 = s * vx + c * vy;  // Command.world_velocity
    const double k = std::sqrt(h / g_);
    const double off_x = (h / g_) * (vel[1] * w) + k * (vel[0] - vr0);
    const double off_y = (h / g_) * (-vel[0] * w) + k * (vel[1] - vr1);
    py::array_t<double> out_a({4, 2});
    double* out = out_a.mutable_data();
    for (int i = 0; i < 4; ++i) {
      out[2 * i] = 0.5 * (hx_w[0][i] + hx_w[1][i]) + off_x;
      out[2 * i + 1] = 0.5 * (hy_w[0][i] + hy_w[1][i]) + off_y;
    }
    return out_a;
  }

 private:
  py::array z_obj_;
  const double* z_ = nullptr;
  py::ssize_t ny_ = 0, nx_ = 0;
  double ox_, oy_, res_, g_;
};

}  // namespace

void bind_nominal(py::module_& mod) {
  py::class_<QuadsdkNominal>(mod, "QuadsdkNominal")
      .def(py::init<py::array, double, double, double, double>())
      .def("nominal", &QuadsdkNominal::nominal);
  py::class_<Raibert>(mod, "Raibert")
      .def(py::init<py::array, double, double, double>())
      .def("nominal", &Raibert::nominal);
}

}  // namespace native
