// episode.loop's fall and field tests in one compiled call (Checks, bit for bit has_fallen
// and Episode.inside_field): course.cpp binds it, episode.cpp calls it after each tick.
#pragma once

#include <cmath>

#include "native.hpp"

namespace native {

// episode.loop's per-tick tests of a state on one terrain and field: has_fallen (trunk
// contact, the base below min_clearance over the terrain under it, |roll| or |pitch| beyond
// max_tilt) and Episode.inside_field (strictly inside the field's inner bounds).
class Checks {
 public:
  Checks(py::array heights, double ox, double oy, double res, double min_clearance,
         double max_tilt, double x_lo, double x_hi, double y_lo, double y_hi)
      : keep_(heights), field_(field_of(heights, ox, oy, res)), min_clearance_(min_clearance),
        max_tilt_(max_tilt), x_lo_(x_lo), x_hi_(x_hi), y_lo_(y_lo), y_hi_(y_hi) {}

  // 1 when the robot has fallen, plus 2 when it is outside the field.
  int check(const py::object& state) const {
    const DIn pos_a = state.attr(s_pos_).cast<DIn>();
    const DIn rpy_a = state.attr(s_rpy_).cast<DIn>();
    const double* pos = in(pos_a, 3, "pos");
    const double* rpy = in(rpy_a, 3, "rpy");
    const double ground = field_.height(pos[0], pos[1]);
    const bool fallen = state.attr(s_trunk_).cast<bool>() || pos[2] - ground < min_clearance_ ||
                        std::fabs(rpy[0]) > max_tilt_ || std::fabs(rpy[1]) > max_tilt_;
    const bool inside = x_lo_ < pos[0] && pos[0] < x_hi_ && y_lo_ < pos[1] && pos[1] < y_hi_;
    return (fallen ? 1 : 0) + (inside ? 0 : 2);
  }

 private:
  py::array keep_;
  Field field_;
  double min_clearance_, max_tilt_, x_lo_, x_hi_, y_lo_, y_hi_;
  const py::str s_pos_{"pos"}, s_rpy_{"rpy"}, s_trunk_{"trunk_contact"};
};

}  // namespace native
