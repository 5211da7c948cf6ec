// bench.stability.StabilityObserver's sample, compiled, bit for bit its Python
// (sim/native/README.md): the foot slip (mj_jac at each stance foot's contact point, the
// horizontal velocity by numpy's own dgemv with the arguments its matmul passes), the support
// region and stance polygon of sim.geometry (`_hull`, `_signed_distance`, `_segment_distance`,
// `_area`, `_shortest_edge`), the momentum (mj_subtreeVel), and at the middle of the ZMP window
// the COP, the COP-IP pendulum (np.linalg.norm and `@` as numpy's ddot, after its `0. +`) and
// the ZMP (`_zmp`), recorded into the observer's own lists and dicts.
//
// Python's float arithmetic is IEEE double arithmetic in the order written, min / max keep
// their comparison rules (py_min / py_max), a float division by zero raises
// ZeroDivisionError, math.atan2 is libm's behind CPython's special cases. math.hypot is not
// libm's hypot (CPython computes its own; the two differ in the last bit now and then), so
// every hypot here is math.hypot itself, called through the C API (about 60 ns).
//
// `sorted(set(points))`: a point equal (==) to an earlier one is dropped (the set keeps the
// first, so of (-0.0, y) and (0.0, y) the first given), and the rest sorted as tuples (x, then
// y where the x are equal). A point with a NaN coordinate equals no other (distinct float
// objects, as tolist() makes them), but where Python puts it depends on the set's iteration
// order (a NaN hashes by its object's address), so it is kept here in the order given (a
// stable insertion sort): a NaN foot does not reach the observer in a trial (a NaN qpos
// ends it as diverged before the next tick).
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include <mujoco/mujoco.h>

#include "native.hpp"

namespace native {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kColMajor = 102;  // CBLAS's column-major order
constexpr int kMaxPoints = 8;   // the most points a hull here is taken of

struct Pt {
  double x, y;
};

// A convex hull, counter-clockwise (sim.geometry._hull's list of points).
struct Hull {
  Pt v[kMaxPoints];
  int n = 0;
};

// Python's float `a / b`.
double py_div(double a, double b) {
  if (b == 0.0) {
    PyErr_SetString(PyExc_ZeroDivisionError, "float division by zero");
    throw py::error_already_set();
  }
  return a / b;
}

// math.atan2: CPython's special cases (m_atan2), else libm's atan2.
double py_atan2(double y, double x) {
  if (std::isnan(x) || std::isnan(y)) return kNan;
  if (std::isinf(y)) {
    if (std::isinf(x)) {
      return std::copysign(std::copysign(1.0, x) == 1.0 ? 0.25 * M_PI : 0.75 * M_PI, y);
    }
    return std::copysign(0.5 * M_PI, y);
  }
  if (std::isinf(x) || y == 0.0) {
    return std::copysign(1.0, x) == 1.0 ? std::copysign(0.0, y) : std::copysign(M_PI, y);
  }
  return std::atan2(y, x);
}

// Python's tuple `a < b` of two (x, y) float tuples.
bool tuple_less(const Pt& a, const Pt& b) { return a.x == b.x ? a.y < b.y : a.x < b.x; }

// The support geometry of sim.geometry, with math.hypot.
class Geometry {
 public:
  Geometry() : hypot_(py::module_::import("math").attr("hypot")) {}

  // math.hypot(a, b).
  double hypot(double a, double b) const {
    PyObject* args[2] = {PyFloat_FromDouble(a), PyFloat_FromDouble(b)};
    if (args[0] == nullptr || args[1] == nullptr) {
      Py_XDECREF(args[0]);
      Py_XDECREF(args[1]);
      throw py::error_already_set();
    }
    PyObject* r = PyObject_Vectorcall(hypot_.ptr(), args, 2, nullptr);
    Py_DECREF(args[0]);
    Py_DECREF(args[1]);
    if (r == nullptr) throw py::error_already_set();
    const double v = PyFloat_AsDouble(r);
    Py_DECREF(r);
    return v;
  }

  // _hull: Andrew's monotone chain of sorted(set(points)).
  static void hull(const Pt* points, int n, Hull& out) {
    if (n > kMaxPoints) throw std::invalid_argument("hull: more than 8 points");
    Pt pts[kMaxPoints];
    int k = 0;
    for (int i = 0; i < n; ++i) {
      bool seen = false;
      for (int j = 0; j < k && !seen; ++j) {
        seen = points[i].x == pts[j].x && points[i].y == pts[j].y;
      }
      if (seen) continue;
      int j = k++;
      for (; j > 0 && tuple_less(points[i], pts[j - 1]); --j) pts[j] = pts[j - 1];
      pts[j] = points[i];
    }
    if (k <= 2) {
      for (int i = 0; i < k; ++i) out.v[i] = pts[i];
      out.n = k;
      return;
    }
    Pt lower[kMaxPoints], upper[kMaxPoints];
    int nl = 0, nu = 0;
    for (int i = 0; i < k; ++i) {
      while (nl >= 2 && cross(lower[nl - 2], lower[nl - 1], pts[i]) <= 1e-12) --nl;
      lower[nl++] = pts[i];
    }
    for (int i = k - 1; i >= 0; --i) {
      while (nu >= 2 && cross(upper[nu - 2], upper[nu - 1], pts[i]) <= 1e-12) --nu;
      upper[nu++] = pts[i];
    }
    int m = 0;
    for (int i = 0; i < nl - 1; ++i) out.v[m++] = lower[i];
    for (int i = 0; i < nu - 1; ++i) out.v[m++] = upper[i];
    out.n = m;
  }

  // _segment_distance.
  double segment_distance(double px, double py, const Pt& a, const Pt& b) const {
    const double abx = b.x - a.x, aby = b.y - a.y;
    const double denom = abx * abx + aby * aby;
    const double t = denom < 1e-18
                         ? 0.0
                         : py_min(1.0, py_max(0.0, ((px - a.x) * abx + (py - a.y) * aby) / denom));
    return hypot(px - a.x - t * abx, py - a.y - t * aby);
  }

  // _signed_distance.
  double signed_distance(double px, double py, const Hull& h) const {
    const int m = h.n;
    if (m == 0) return kNan;
    if (m == 1) return -hypot(px - h.v[0].x, py - h.v[0].y);
    if (m == 2) return -segment_distance(px, py, h.v[0], h.v[1]);
    double inside = kInf;
    for (int i = 0; i < m; ++i) {
      const Pt &a = h.v[i], &b = h.v[(i + 1) % m];
      const double ex = b.x - a.x, ey = b.y - a.y;
      const double d = py_div(ex * (py - a.y) - ey * (px - a.x), hypot(ex, ey));
      if (d < 0.0) {
        double least = segment_distance(px, py, h.v[0], h.v[1 % m]);
        for (int j = 1; j < m; ++j) {
          least = py_min(least, segment_distance(px, py, h.v[j], h.v[(j + 1) % m]));
        }
        return -least;
      }
      inside = py_min(inside, d);
    }
    return inside;
  }

  // _area (sum() from the int 0: 0.0 + the first term, then in order).
  static double area(const Hull& h) {
    const int m = h.n;
    if (m < 3) return 0.0;
    double s = 0.0;
    for (int i = 0; i < m; ++i) {
      const Pt &a = h.v[i], &b = h.v[(i + 1) % m];
      s += a.x * b.y - b.x * a.y;
    }
    return 0.5 * s;
  }

  // _shortest_edge.
  double shortest_edge(const Hull& h) const {
    const int m = h.n;
    if (m < 2) return kNan;
    if (m == 2) return hypot(h.v[1].x - h.v[0].x, h.v[1].y - h.v[0].y);
    double least = kInf;
    for (int i = 0; i < m; ++i) {
      const Pt &a = h.v[i], &b = h.v[(i + 1) % m];
      const double e = hypot(b.x - a.x, b.y - a.y);
      least = i == 0 ? e : py_min(least, e);
    }
    return least;
  }

  // _zmp: false where it returns None.
  static bool zmp(double cx, double cy, double cz, const double* p_dot, const double* l_dot,
                  double mass, double ground_z, double g, double& x, double& y) {
    const double fz = mass * g + p_dot[2];
    if (!(fz > 1e-9)) return false;
    const double h = cz - ground_z;
    x = cx - (l_dot[1] + h * p_dot[0]) / fz;
    y = cy + (l_dot[0] - h * p_dot[1]) / fz;
    return std::isfinite(x) && std::isfinite(y);
  }

  // bench.stability.cop_ip: (tilt, angular acceleration), NaN, NaN for a pendulum under 1 um.
  std::pair<double, double> cop_ip(const double* com, const double* cop3,
                                   const double* com_acc) const {
    const ddot_t ddot = blas().ddot;
    double u[3], n[3], perp[3];
    for (int k = 0; k < 3; ++k) u[k] = com[k] - cop3[k];
    const double length = std::sqrt(0.0 + ddot(3, u, 1, u, 1));  // np.linalg.norm
    if (length < 1e-6) return {kNan, kNan};
    const double tilt = py_atan2(hypot(u[0], u[1]), u[2]);
    for (int k = 0; k < 3; ++k) n[k] = u[k] / length;
    const double an = 0.0 + ddot(3, com_acc, 1, n, 1);  // a @ n
    for (int k = 0; k < 3; ++k) perp[k] = com_acc[k] - an * n[k];
    return {tilt, py_div(std::sqrt(0.0 + ddot(3, perp, 1, perp, 1)), length)};
  }

 private:
  static double cross(const Pt& o, const Pt& a, const Pt& b) {
    return (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
  }

  py::object hypot_;
};

// The criteria the sampler records through StabilityObserver._record, in its order of names.
enum Criterion { kMargin, kCopMargin, kZmpMargin, kZmpCopDist, kTilt, kAngacc, kCriteria };
constexpr const char* kNames[kCriteria] = {"margin",       "cop_margin",  "zmp_margin",
                                           "zmp_cop_dist", "cop_ip_tilt", "cop_ip_angacc"};

void append(PyObject* list, double value) {
  PyObject* f = PyFloat_FromDouble(value);
  if (f == nullptr) throw py::error_already_set();
  const int rc = PyList_Append(list, f);
  Py_DECREF(f);
  if (rc != 0) throw py::error_already_set();
}

class StabilitySampler {
 public:
  // The observer's world (MjModel / MjData by address, kept alive), base body, the four foot
  // bodies, the subtree mass [kg], the foot radius [m], the sampling period [s], the nominal
  // support area [m^2], g [m/s^2], its MetricsConfig values and trace stride (samples), and
  // the lists and dicts the observer records into: values {criterion: list} (with "edge" and
  // "area"), after {criterion: list}, first {criterion: t}, VIOLATION, the trace list, and the
  // fault injector (None: the trial has no faults).
  StabilitySampler(std::uintptr_t model, std::uintptr_t data, py::object keep_model,
                   py::object keep_data, int base_body, std::vector<int> foot_bodies, double mass,
                   double radius, double dt, double nominal_area, double gravity,
                   double min_force, double load_gate, double fault_window, int zmp_window,
                   int trace_stride, py::dict values, py::dict after, py::dict first,
                   py::dict violation, py::list trace, py::object faults)
      : m_(reinterpret_cast<mjModel*>(model)), d_(reinterpret_cast<mjData*>(data)),
        keep_model_(std::move(keep_model)), keep_data_(std::move(keep_data)), base_(base_body),
        foot_body_(std::move(foot_bodies)), mass_(mass), radius_(radius), dt_(dt),
        nominal_area_(nominal_area), gravity_(gravity), min_force_(min_force),
        load_gate_(load_gate), fault_window_(fault_window), stride_(trace_stride),
        values_(std::move(values)), after_(std::move(after)), first_(std::move(first)),
        trace_(std::move(trace)), faults_(std::move(faults)) {
    if (foot_body_.size() != 4) throw std::invalid_argument("StabilitySampler: 4 feet expected");
    for (int b : foot_body_) check_body(b);
    check_body(base_);
    if (zmp_window < 0) throw std::invalid_argument("StabilitySampler: zmp_window < 0");
    if (stride_ < 1) throw std::invalid_argument("StabilitySampler: trace stride < 1");
    window_.resize(static_cast<size_t>(zmp_window) + 1);
    jacp_.assign(3 * static_cast<size_t>(m_->nv), 0.0);
    gemv_ = blas().gemv;
    for (int c = 0; c < kCriteria; ++c) {
      Crit& k = crit_[c];
      k.key = py::str(kNames[c]);
      k.list = list_of(values_, kNames[c]);
      if (violation.contains(k.key)) {
        auto how = violation[k.key].cast<py::tuple>();
        k.watch = true;
        k.less = how[0].cast<std::string>() == "<";
        k.limit = how[1].cast<double>();
      }
      if (!faults_.is_none() && after_.contains(k.key)) k.after = list_of(after_, kNames[c]);
    }
    edge_ = list_of(values_, "edge");
    area_ = list_of(values_, "area");
  }

  // The sample of StabilityObserver.on_step after its gating, at time t [s], of the stance
  // flags contact (4,), the feet (4, 3) [m], the COM com (3,) [m] and World.terrain_impulse
  // (4 floats).
  void sample(double t, const BIn& contact_a, const DIn& feet_a, const DIn& com_a,
              py::handle impulse) {
    const bool* contact = in(contact_a, 4, "contact");
    const double* feet = in(feet_a, 12, "feet");
    const double* com = in(com_a, 3, "com");
    Entry e;
    read_impulse(impulse, e.impulse);
    for (int i = 0; i < 4; ++i) {
      if (contact[i]) slip_ += slip_speed(i, feet + 3 * i) * dt_;
    }
    const double cx = com[0], cy = com[1], cz = com[2];
    Pt pts[4];
    for (int i = 0; i < 4; ++i) pts[i] = {feet[3 * i], feet[3 * i + 1]};
    Geometry::hull(pts, 4, e.region);
    const double margin = geo_.signed_distance(cx, cy, e.region);
    record(kMargin, margin, t);
    int ns = 0;
    for (int i = 0; i < 4; ++i) {
      if (contact[i]) pts[ns++] = {feet[3 * i], feet[3 * i + 1]};
    }
    if (ns >= 2) {
      Hull h;
      Geometry::hull(pts, ns, h);
      append(edge_.ptr(), geo_.shortest_edge(h));
      if (ns >= 3) append(area_.ptr(), py_div(Geometry::area(h), nominal_area_));
    }
    mj_subtreeVel(m_, d_);  // _momentum
    const double* v = d_->subtree_linvel + 3 * base_;
    const double* l = d_->subtree_angmom + 3 * base_;
    e.t = t;
    for (int k = 0; k < 3; ++k) {
      e.p[k] = mass_ * v[k];
      e.l[k] = l[k];
    }
    e.com[0] = cx;
    e.com[1] = cy;
    e.com[2] = cz;
    e.margin = margin;
    // the deque's append with maxlen: the oldest entry goes once it is full
    window_[(head_ + count_) % window_.size()] = e;
    if (count_ < window_.size()) {
      ++count_;
    } else {
      head_ = (head_ + 1) % window_.size();
    }
    if (count_ == window_.size()) mid_window();
  }

  // _slip_speed: the horizontal speed of foot `leg`'s contact point [m/s].
  double slip_speed(int leg, const double* foot) {
    const double point[3] = {foot[0], foot[1], foot[2] - radius_};
    mj_jac(m_, d_, jacp_.data(), nullptr, point, foot_body_[leg]);
    // self._jacp[0:2] @ qvel: numpy's matmul calls dgemv column-major, transposed, lda nv
    double vel[2];
    const int64_t nv = m_->nv;
    gemv_(kColMajor, kTrans, nv, 2, 1.0, jacp_.data(), nv, d_->qvel, 1, 0.0, vel, 1);
    return geo_.hypot(vel[0], vel[1]);
  }

  double slip() const { return slip_; }
  const Geometry& geometry() const { return geo_; }

 private:
  struct Entry {
    double t = 0.0, p[3] = {}, l[3] = {}, com[3] = {}, impulse[4] = {};
    Hull region;
    double margin = 0.0;
  };
  struct Crit {
    py::object key;
    py::object list;   // values[name]
    py::object after;  // after[name], where a faulty trial keeps it (else null)
    bool watch = false, less = false;
    double limit = 0.0;
  };

  void check_body(int b) const {
    if (b < 0 || b >= m_->nbody) throw std::invalid_argument("StabilitySampler: bad body id");
  }

  static py::object list_of(const py::dict& d, const char* name) {
    py::object v = d[py::str(name)];
    if (!PyList_Check(v.ptr())) throw std::invalid_argument(std::string(name) + ": not a list");
    return v;
  }

  // World.terrain_impulse: a tuple of 4 floats (any sequence of 4 numbers).
  static void read_impulse(py::handle impulse, double* out) {
    PyObject* p = impulse.ptr();
    if (PyTuple_CheckExact(p) && PyTuple_GET_SIZE(p) == 4) {
      for (int k = 0; k < 4; ++k) {
        out[k] = PyFloat_AsDouble(PyTuple_GET_ITEM(p, k));
        if (out[k] == -1.0 && PyErr_Occurred()) throw py::error_already_set();
      }
      return;
    }
    if (!PySequence_Check(p) || PySequence_Size(p) != 4) {
      PyErr_Clear();
      throw std::invalid_argument("terrain_impulse: 4 floats expected");
    }
    auto s = py::reinterpret_borrow<py::sequence>(impulse);
    for (int k = 0; k < 4; ++k) out[k] = s[k].cast<double>();
  }

  // _record.
  void record(int c, double value, double t) {
    Crit& k = crit_[c];
    append(k.list.ptr(), value);
    if (k.watch && (k.less ? value < k.limit : value > k.limit)) {
      const int has = PyDict_Contains(first_.ptr(), k.key.ptr());
      if (has < 0) throw py::error_already_set();
      if (has == 0) first_[k.key] = t;
    }
    if (k.after) record_after(k.after.ptr(), value, t);
  }

  // _record_after: the onset looked up at the first record after the fault, then kept.
  void record_after(PyObject* list, double value, double t) {
    if (!has_onset_) {
      py::object onset = faults_.attr("response_onset");
      if (onset.is_none()) return;
      onset_ = onset.cast<double>();
      has_onset_ = true;
    }
    if (onset_ <= t && t <= onset_ + fault_window_) append(list, value);
  }

  const Entry& at(size_t i) const { return window_[(head_ + i) % window_.size()]; }

  // _mid_window.
  void mid_window() {
    const Entry &first = at(0), &mid = at(count_ / 2), &last = at(count_ - 1);
    const double span = last.t - first.t;
    const double t = mid.t, margin = mid.margin;
    const double* com = mid.com;
    double sums[4];
    for (int k = 0; k < 4; ++k) sums[k] = last.impulse[k] - first.impulse[k];
    const double fz = span > 0.0 ? sums[0] / span : 0.0;
    double cop_margin = kNan, zx = kNan, zy = kNan, zmp_margin = kNan, px = kNan, py = kNan;
    if (fz > min_force_ && span > 0.0) {
      const double cop3[3] = {py_div(sums[1], sums[0]), py_div(sums[2], sums[0]),
                              py_div(sums[3], sums[0])};
      px = cop3[0];
      py = cop3[1];
      cop_margin = geo_.signed_distance(px, py, mid.region);
      record(kCopMargin, cop_margin, t);
      double p_dot[3], l_dot[3], acc[3];
      for (int k = 0; k < 3; ++k) {
        p_dot[k] = (last.p[k] - first.p[k]) / span;
        l_dot[k] = (last.l[k] - first.l[k]) / span;
        acc[k] = p_dot[k] / mass_;  // np.array(p_dot) / mass
      }
      const auto [tilt, angacc] = geo_.cop_ip(com, cop3, acc);
      if (std::isfinite(tilt)) {
        record(kTilt, tilt, t);
        record(kAngacc, angacc, t);
      }
      const double weight = mass_ * gravity_;
      const double gate = load_gate_ * weight;
      if (weight + p_dot[2] > gate && fz > gate) {
        double x, y;
        if (Geometry::zmp(com[0], com[1], com[2], p_dot, l_dot, mass_, cop3[2], gravity_, x,
                          y)) {
          zx = x;
          zy = y;
          zmp_margin = geo_.signed_distance(zx, zy, mid.region);
          record(kZmpMargin, zmp_margin, t);
          record(kZmpCopDist, geo_.hypot(zx - px, zy - py), t);
        }
      }
    }
    if (samples_ % stride_ == 0) {
      py::tuple row = py::make_tuple(t, margin, cop_margin, zmp_margin, com[0], com[1], px, py,
                                     zx, zy);
      if (PyList_Append(trace_.ptr(), row.ptr()) != 0) throw py::error_already_set();
    }
    ++samples_;
  }

  mjModel* m_;
  mjData* d_;
  py::object keep_model_, keep_data_;
  int base_;
  std::vector<int> foot_body_;
  double mass_, radius_, dt_, nominal_area_, gravity_, min_force_, load_gate_, fault_window_;
  long stride_;
  py::dict values_, after_, first_;
  py::list trace_;
  py::object faults_;
  Geometry geo_;
  Crit crit_[kCriteria];
  py::object edge_, area_;
  std::vector<Entry> window_;
  size_t head_ = 0, count_ = 0;
  std::vector<double> jacp_;
  gemv_t gemv_ = nullptr;
  double slip_ = 0.0;
  long samples_ = 0;
  bool has_onset_ = false;
  double onset_ = 0.0;
};

// The geometry on Python's lists of (x, y) tuples, for the tests.
using Points = std::vector<std::pair<double, double>>;

Hull to_hull(const Points& p) {
  if (p.size() > kMaxPoints) throw std::invalid_argument("more than 8 points");
  Hull h;
  for (const auto& [x, y] : p) h.v[h.n++] = {x, y};
  return h;
}

Points from_hull(const Hull& h) {
  Points out;
  for (int i = 0; i < h.n; ++i) out.emplace_back(h.v[i].x, h.v[i].y);
  return out;
}

}  // namespace

void bind_stability(py::module_& mod) {
  py::class_<StabilitySampler>(mod, "StabilitySampler")
      .def(py::init<std::uintptr_t, std::uintptr_t, py::object, py::object, int,
                    std::vector<int>, double, double, double, double, double, double, double,
                    double, int, int, py::dict, py::dict, py::dict, py::dict, py::list,
                    py::object>())
      .def("sample", &StabilitySampler::sample)
      .def("slip_speed",
           [](StabilitySampler& s, int leg, const DIn& foot) {
             if (leg < 0 || leg > 3) throw std::invalid_argument("slip_speed: leg 0..3");
             return s.slip_speed(leg, in(foot, 3, "foot"));
           })
      .def_property_readonly("slip", &StabilitySampler::slip);
  py::class_<Geometry>(mod, "StabilityGeometry")
      .def(py::init<>())
      .def("hull",
           [](const Geometry&, const Points& p) {
             Hull in = to_hull(p), out;
             Geometry::hull(in.v, in.n, out);
             return from_hull(out);
           })
      .def("signed_distance",
           [](const Geometry& g, double px, double py, const Points& h) {
             return g.signed_distance(px, py, to_hull(h));
           })
      .def("segment_distance",
           [](const Geometry& g, double px, double py, std::pair<double, double> a,
              std::pair<double, double> b) {
             return g.segment_distance(px, py, {a.first, a.second}, {b.first, b.second});
           })
      .def("area", [](const Geometry&, const Points& h) { return Geometry::area(to_hull(h)); })
      .def("shortest_edge",
           [](const Geometry& g, const Points& h) { return g.shortest_edge(to_hull(h)); })
      .def("zmp",
           [](const Geometry&, double cx, double cy, double cz, std::vector<double> p_dot,
              std::vector<double> l_dot, double mass, double ground_z,
              double g) -> py::object {
             if (p_dot.size() != 3 || l_dot.size() != 3) {
               throw std::invalid_argument("zmp: 3 momentum rates each");
             }
             double x, y;
             if (!Geometry::zmp(cx, cy, cz, p_dot.data(), l_dot.data(), mass, ground_z, g, x, y)) {
               return py::none();
             }
             return py::make_tuple(x, y);
           })
      .def("cop_ip",
           [](const Geometry& g, const DIn& com, const DIn& cop3, const DIn& acc) {
             return g.cop_ip(in(com, 3, "com"), in(cop3, 3, "cop3"), in(acc, 3, "com_acc"));
           })
      .def("hypot", &Geometry::hypot)
      .def_static("atan2", &py_atan2);
}

}  // namespace native
