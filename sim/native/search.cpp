// Quad-SDK's spiral search of planners.quadsdk.QuadSDKPlanner (`_disk`, `hazard_near`,
// `search`, its guard-aware step's candidates and costs), compiled, bit for bit its numpy
// (sim/native/README.md): the disk's cells gathered from the padded traversability layer at
// the same indices (np.rint is libm's rint, a float's cast to an index is x86-64's
// truncating conversion, np.minimum / np.maximum of integers), the cost off_norm + w ·
// hypot(offset + p_nom − p_prev) (np.hypot is libm's hypot), +inf on invalid cells, and
// np.argmin's first least cost (its first NaN, if any).
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <cmath>
#include <limits>

#include "native.hpp"

namespace native {
namespace {

// numpy's float64 -> intp cast: on x86-64 the truncating cvttsd2si, INT64_MIN for NaN and out
// of range (elsewhere the same rule spelled out; a cast there is the platform's own)
int64_t to_index(double x) {
#if defined(__SSE2__)
  return _mm_cvttsd_si64(_mm_set_sd(x));
#else
  if (!(x > -9.2233720368547758e18 && x < 9.2233720368547758e18)) {
    return std::numeric_limits<int64_t>::min();
  }
  return static_cast<int64_t>(x);
#endif
}

class Spiral {
 public:
  // The padded traversability layer (ny + 2 pad, nx + 2 pad), the map's origin, resolution
  // and unpadded shape, the disk's radius r in cells and the pad, its cells' offsets (di, dj)
  // in spiral order with their metric offsets off (K, 2) and norms off_norm (K,).
  Spiral(py::array trav_pad, py::array z_pad, double ox, double oy, double res, int nx, int ny,
         int r, int pad, py::array di, py::array dj, py::array off, py::array off_norm)
      : ox_(ox), oy_(oy), res_(res), nx_(nx), ny_(ny), r_(r), pad_(pad) {
    trav_ = trav_pad.cast<Arr>();
    z_ = z_pad.cast<Arr>();
    if (trav_.ndim() != 2) throw std::invalid_argument("Spiral: a 2-D padded layer expected");
    if (z_.ndim() != 2 || z_.shape(0) != trav_.shape(0) || z_.shape(1) != trav_.shape(1)) {
      throw std::invalid_argument("Spiral: the padded heights differ in shape from the layer");
    }
    rows_ = trav_.shape(0);
    cols_ = trav_.shape(1);
    auto ints = [](py::array a) {
      return a.cast<py::array_t<int64_t, py::array::c_style | py::array::forcecast>>();
    };
    di_ = ints(di);
    dj_ = ints(dj);
    off_ = off.cast<Arr>();
    off_norm_ = off_norm.cast<Arr>();
    K_ = static_cast<int>(di_.size());
    if (dj_.size() != K_ || off_.size() != 2 * K_ || off_norm_.size() != K_) {
      throw std::invalid_argument("Spiral: di, dj, off, off_norm sizes differ");
    }
    // every gathered cell must lie in the padded layer (the Python side's indices do)
    for (int k = 0; k < K_; ++k) {
      const int64_t a = di_.data()[k], b = dj_.data()[k];
      if (std::abs(a) > r_ || std::abs(b) > r_) throw std::invalid_argument("Spiral: offset > r");
    }
    if (pad_ < 2 * r_ + 2 || rows_ != ny_ + 2 * pad_ || cols_ != nx_ + 2 * pad_) {
      throw std::invalid_argument("Spiral: the pad does not hold the disk");
    }
  }

  // hazard_near: whether each foothold's disk holds a cell with trav <= threshold (4,).
  py::array_t<bool> hazard_near(const DIn& p_nom_a, double threshold) {
    const double* p = in(p_nom_a, 8, "p_nom");
    py::array_t<bool> out(4);
    bool* o = out.mutable_data();
    for (int leg = 0; leg < 4; ++leg) {
      int64_t i0, j0;
      centre(p + 2 * leg, &i0, &j0);
      bool any = false;
      for (int k = 0; k < K_ && !any; ++k) any = cell(i0, j0, k) <= threshold;
      o[leg] = any;
    }
    return out;
  }

  // search's unguarded part: (k (4,) the chosen cell, found (4,), valid_nominal (4,)).
  py::tuple search(const DIn& p_nom_a, const DIn& p_prev_a, double threshold, double w) {
    const double* p = in(p_nom_a, 8, "p_nom");
    const double* q = in(p_prev_a, 8, "p_prev");
    py::array_t<int64_t> k_a(4);
    py::array_t<bool> found_a(4), nominal_a(4);
    int64_t* kk = k_a.mutable_data();
    bool* found = found_a.mutable_data();
    bool* nominal = nominal_a.mutable_data();
    const double inf = std::numeric_limits<double>::infinity();
    for (int leg = 0; leg < 4; ++leg) {
      int64_t i0, j0;
      centre(p + 2 * leg, &i0, &j0);
      const double d0 = p[2 * leg] - q[2 * leg], d1 = p[2 * leg + 1] - q[2 * leg + 1];
      int best = -1;
      double best_cost = inf;
      bool best_valid = false, seen_nan = false;
      for (int k = 0; k < K_; ++k) {
        const bool valid = cell(i0, j0, k) > threshold;
        if (k == 0) nominal[leg] = valid;
        if (seen_nan) continue;  // np.argmin: the first NaN wins
        const double cost = valid ? cost_of(k, d0, d1, w) : inf;
        if (std::isnan(cost) || best < 0 || cost < best_cost) {
          seen_nan = std::isnan(cost);
          best = k;
          best_cost = cost;
          best_valid = valid;
        }
      }
      kk[leg] = best;
      found[leg] = best_valid;
    }
    return py::make_tuple(k_a, found_a, nominal_a);
  }

  // search's guard-aware step, its inputs: the candidates (4, K, 3) (p_nom + offset, the
  // padded inpainted height + toe), their cost (4, K) (+inf where invalid) and validity.
  py::tuple candidates(const DIn& p_nom_a, const DIn& p_prev_a, double threshold, double w,
                       double toe) {
    const double* p = in(p_nom_a, 8, "p_nom");
    const double* q = in(p_prev_a, 8, "p_prev");
    py::array_t<double> cand_a({4, K_, 3});
    py::array_t<double> cost_a({4, K_});
    py::array_t<bool> valid_a({4, K_});
    double* cand = cand_a.mutable_data();
    double* cost = cost_a.mutable_data();
    bool* valid = valid_a.mutable_data();
    const double* off = off_.data();
    const double inf = std::numeric_limits<double>::infinity();
    for (int leg = 0; leg < 4; ++leg) {
      int64_t i0, j0;
      centre(p + 2 * leg, &i0, &j0);
      const double d0 = p[2 * leg] - q[2 * leg], d1 = p[2 * leg + 1] - q[2 * leg + 1];
      for (int k = 0; k < K_; ++k) {
        const int64_t at = index(i0, j0, k);
        const bool ok = trav_.data()[at] > threshold;
        valid[leg * K_ + k] = ok;
        cost[leg * K_ + k] = ok ? cost_of(k, d0, d1, w) : inf;
        double* out = cand + (static_cast<size_t>(leg) * K_ + k) * 3;
        out[0] = p[2 * leg] + off[2 * k];
        out[1] = p[2 * leg + 1] + off[2 * k + 1];
        out[2] = z_.data()[at] + toe;
      }
    }
    return py::make_tuple(cand_a, cost_a, valid_a);
  }

 private:
  // off_norm + w * hypot(off + (p_nom - p_prev)) of cell k, (d0, d1) = p_nom - p_prev
  double cost_of(int k, double d0, double d1, double w) const {
    const double* off = off_.data();
    return off_norm_.data()[k] + w * std::hypot(off[2 * k] + d0, off[2 * k + 1] + d1);
  }
  int64_t index(int64_t i0, int64_t j0, int k) const {
    const int64_t jj = j0 + (dj_.data()[k] + pad_), ii = i0 + (di_.data()[k] + pad_);
    return jj * cols_ + ii;
  }
  void centre(const double* xy, int64_t* i0, int64_t* j0) const {
    int64_t i = to_index(std::rint((xy[0] - ox_) / res_));
    int64_t j = to_index(std::rint((xy[1] - oy_) / res_));
    const int64_t lo = -r_ - 1;
    i = std::min<int64_t>(std::max<int64_t>(i, lo), nx_ + r_);
    j = std::min<int64_t>(std::max<int64_t>(j, lo), ny_ + r_);
    *i0 = i;
    *j0 = j;
  }
  double cell(int64_t i0, int64_t j0, int k) const { return trav_.data()[index(i0, j0, k)]; }

  double ox_, oy_, res_;
  int64_t nx_, ny_, r_, pad_;
  Arr trav_, z_, off_, off_norm_;
  py::array_t<int64_t, py::array::c_style | py::array::forcecast> di_, dj_;
  int K_ = 0;
  int64_t rows_ = 0, cols_ = 0;
};

}  // namespace

void bind_search(py::module_& mod) {
  py::class_<Spiral>(mod, "Spiral")
      .def(py::init<py::array, py::array, double, double, double, int, int, int, int, py::array,
                    py::array, py::array, py::array>())
      .def("hazard_near", &Spiral::hazard_near)
      .def("search", &Spiral::search)
      .def("candidates", &Spiral::candidates);
}

}  // namespace native
