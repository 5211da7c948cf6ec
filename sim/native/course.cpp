// The trial loop's per-tick geometry, compiled, bit for bit its Python
// (sim/native/README.md): episode.course.CommandCourse.measure (the nearest point of the
// commanded polyline), sim.terrain.Heightfield.height_at and episode.loop's fall and field
// tests (Checks).
//
// Python's float arithmetic is IEEE double arithmetic in the order written, its min / max are
// reproduced with their comparison, int() of a non-negative float truncates, math.cos / sin /
// copysign are libm's. math.hypot is not libm's hypot (CPython computes its own, and the two
// differ in the last bit now and then), so the lengths that enter arithmetic are math.hypot's:
// the polyline's segments are measured by the Python side when they are added, and of the
// distances to the segments, libm's hypot only ranks them: those within a few ulps of the
// least are measured again by math.hypot itself, and compared as the loop compares them.
#include <cmath>
#include <limits>
#include <vector>

#include "checks.hpp"
#include "native.hpp"

namespace native {
namespace {

class Course {
 public:
  Course() { hypot_ = py::module_::import("math").attr("hypot"); }

  // CommandCourse.measure on the polyline's n stored vertices (px, py, their arc lengths
  // cum, the lengths seg of the n − 1 segments between them), the moving reference point
  // (cur_x, cur_y) at arc length arc, and the last nearest segment: (along, cross, nearest).
  py::tuple measure(double x, double y, const DIn& px_a, const DIn& py_a, const DIn& cum_a,
                    const DIn& seg_a, int n, double cur_x, double cur_y, double arc,
                    int nearest, int back, int ahead, double start_yaw, double dir) {
    if (n < 1 || px_a.size < n || py_a.size < n || cum_a.size < n || seg_a.size < n - 1) {
      throw std::invalid_argument("measure: fewer stored vertices than n");
    }
    const double *px = px_a.data, *py = py_a.data, *cum = cum_a.data;
    const double* seg = seg_a.data;
    const bool extra = n == 1 || px[n - 1] != cur_x || py[n - 1] != cur_y;
    const int total = n + (extra ? 1 : 0);
    auto X = [&](int i) { return i < n ? px[i] : cur_x; };
    auto Y = [&](int i) { return i < n ? py[i] : cur_y; };
    const double cum_last = total - 1 < n ? cum[total - 1] : arc;
    if (total < 2 || cum_last <= 1e-12) {  // no motion commanded yet: the line ahead
      const double h = start_yaw + dir;
      const double dx = x - px[0], dy = y - py[0];
      const double along = dx * std::cos(h) + dy * std::sin(h);
      const double cross = -dx * std::sin(h) + dy * std::cos(h);
      return py::make_tuple(along, cross, nearest);
    }
    const int lo = nearest - back > 0 ? nearest - back : 0;
    const int last = total - 2;
    const int hi = last < nearest + ahead ? last : nearest + ahead;
    cand_.clear();
    double least = std::numeric_limits<double>::infinity();
    for (int i = lo; i <= hi; ++i) {
      const double ax = X(i), ay = Y(i);
      const double ex = X(i + 1) - ax, ey = Y(i + 1) - ay;
      const double sg = i + 1 < n ? seg[i] : exact_hypot(ex, ey);
      if (sg < 1e-12) continue;
      double s = ((x - ax) * ex + (y - ay) * ey) / sg;
      if (i > 0) s = py_max(s, 0.0);
      if (i < last) s = py_min(s, sg);
      const double qx = ax + s * ex / sg, qy = ay + s * ey / sg;
      const double dx = x - qx, dy = y - qy;
      const double d = std::hypot(dx, dy);
      if (!std::isfinite(d)) continue;  // never below the loop's best (inf, or NaN)
      cand_.push_back({i, s, dx, dy, d, ex * (y - ay) - ey * (x - ax)});
      if (d < least) least = d;
    }
    double best_d = std::numeric_limits<double>::infinity(), along = 0.0, cross = 0.0;
    int best_i = lo;
    const double bound = least + least * 1e-14;  // math.hypot is within an ulp or two
    for (const Cand& c : cand_) {
      if (c.approx > bound) continue;
      const double d = exact_hypot(c.dx, c.dy);
      if (d < best_d) {
        best_d = d;
        along = (c.i < n ? cum[c.i] : arc) + c.s;
        cross = d > 0 ? std::copysign(d, c.side) : 0.0;
        best_i = c.i;
      }
    }
    return py::make_tuple(along, cross, best_i);
  }

 private:
  struct Cand {
    int i;
    double s, dx, dy, approx, side;
  };
  double exact_hypot(double a, double b) { return hypot_(a, b).cast<double>(); }

  py::object hypot_;
  std::vector<Cand> cand_;
};

// Heightfield.height_at: the height of the terrain's triangle under (x, y).
double height_at(const DIn& H_a, double ox, double oy, double res, double x, double y) {
  if (H_a.nd != 2 || H_a.dim0 < 2 || H_a.dim1 < 2) {
    throw std::invalid_argument("height_at: a 2-D heights array of at least 2 x 2 expected");
  }
  const Field f{H_a.data, static_cast<long>(H_a.dim0), static_cast<long>(H_a.dim1), ox, oy, res};
  return f.height(x, y);
}

// Heightfield.height_xy: height_at of each point of xy (n, 2).
py::array_t<double> height_xy(const DIn& H_a, double ox, double oy, double res, const DIn& xy_a) {
  if (H_a.nd != 2 || H_a.dim0 < 2 || H_a.dim1 < 2) {
    throw std::invalid_argument("height_xy: a 2-D heights array of at least 2 x 2 expected");
  }
  if (xy_a.nd != 2 || xy_a.dim1 != 2) throw std::invalid_argument("height_xy: xy (n, 2)");
  const Field f{H_a.data, static_cast<long>(H_a.dim0), static_cast<long>(H_a.dim1), ox, oy, res};
  py::array_t<double> out(xy_a.dim0);
  double* z = out.mutable_data();
  for (py::ssize_t i = 0; i < xy_a.dim0; ++i) z[i] = f.height(xy_a.data[2 * i], xy_a.data[2 * i + 1]);
  return out;
}

}  // namespace

void bind_course(py::module_& mod) {
  py::class_<Course>(mod, "Course").def(py::init<>()).def("measure", &Course::measure);
  py::class_<Checks>(mod, "Checks")
      .def(py::init<py::array, double, double, double, double, double, double, double, double,
                    double>())
      .def("check", &Checks::check);
  mod.def("height_at", &height_at, "Heightfield.height_at on its heights array.");
  mod.def("height_xy", &height_xy, "Heightfield.height_xy on its heights array.");
}

}  // namespace native
