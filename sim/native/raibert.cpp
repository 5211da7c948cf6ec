// planners.raibert.RaibertPlanner.nominal (with planners.base.predicted_hips) in one compiled
// call, bit for bit its Python: the element-wise arithmetic in its order, libm's cos and sin
// (numpy's on a CPU where they are libm's: the Python side checks, sim.native.libm_is_numpys),
// np.clip's NaN rule, the heightfield's height under each foothold.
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
    bool finite = std::isfinite(yaw) && std::isfinite(vx) && std::isfinite(vy) &&
                  std::isfinite(yaw_rate) && std::isfinite(stance_time);
    for (int i = 0; i < 3; ++i) finite = finite && std::isfinite(pos[i]) && std::isfinite(vel[i]);
    for (int i = 0; i < 4; ++i) finite = finite && std::isfinite(t[i]);
    for (int i = 0; i < 12; ++i) finite = finite && std::isfinite(hips[i]);
    if (!finite) return py::none();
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

}  // namespace

void bind_raibert(py::module_& mod) {
  py::class_<Raibert>(mod, "Raibert")
      .def(py::init<py::array, double, double, double>())
      .def("nominal", &Raibert::nominal);
}

}  // namespace native
