// What the compiled parts of sim.native share: array conversions and numpy's BLAS.
#pragma once

#include <chrono>
#include <cmath>
#include <cstdint>
#include <initializer_list>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

namespace native {

namespace py = pybind11;

// CBLAS (ILP64, numpy's scipy_openblas64_): enums as ints, integers 64-bit.
constexpr int kRowMajor = 101, kNoTrans = 111, kTrans = 112;
using gemm_t = void (*)(int, int, int, int64_t, int64_t, int64_t, double, const double*,
                        int64_t, const double*, int64_t, double, double*, int64_t);
using gemv_t = void (*)(int, int, int64_t, int64_t, double, const double*, int64_t,
                        const double*, int64_t, double, double*, int64_t);
using ddot_t = double (*)(int64_t, const double*, int64_t, const double*, int64_t);

struct Blas {
  gemm_t gemm = nullptr;
  gemv_t gemv = nullptr;
  ddot_t ddot = nullptr;
};

// numpy's dgemm / dgemv / ddot, found by `init_blas` (sim/native/__init__.py calls it on import);
// throws before that.
const Blas& blas();
void init_blas(const std::string& path);

// A per-call input: read in place when it is C-contiguous float64, else through a copy.
using Arr = py::array_t<double, py::array::c_style | py::array::forcecast>;

inline const double* in(const Arr& a, py::ssize_t size, const char* name) {
  if (a.size() != size) {
    throw std::invalid_argument(std::string(name) + ": wrong size");
  }
  return a.data();
}

// A per-call input read in place without numpy's conversion: a C-contiguous, aligned,
// native-order ndarray of T is taken as it is (pybind11's array_t caster sends every argument
// through numpy's PyArray_FromAny, about 0.4 us each, the largest part of a call's cost);
// anything else is converted as array_t<T, c_style | forcecast> converts it.
template <typename T>
struct In {
  py::object keep;  // the array (or its converted copy), alive for the call
  const T* data = nullptr;
  py::ssize_t size = 0;
  int nd = 0;
  py::ssize_t dim0 = 0, dim1 = 0;  // the first two dimensions (0 where there are fewer)
};
using DIn = In<double>;
using BIn = In<bool>;

template <typename T>
inline const T* in(const In<T>& a, py::ssize_t size, const char* name) {
  if (a.size != size) {
    throw std::invalid_argument(std::string(name) + ": wrong size");
  }
  return a.data;
}

// A buffer of the Python side that is written into (or read every call): never a copy.
inline double* bound(const py::array& a, py::ssize_t size, const char* name) {
  const bool ok = a.dtype().is(py::dtype::of<double>()) &&
                  (a.flags() & py::array::c_style) && a.writeable() && a.size() == size;
  if (!ok) {
    throw std::invalid_argument(std::string(name) +
                                ": not a writeable C-contiguous float64 array of its size");
  }
  return static_cast<double*>(a.request().ptr);
}

// Whether the n values at p (or the values listed) are all finite: the compiled parts hand
// a non-finite input back to the Python path, whose errors are its own.
inline bool all_finite(const double* p, py::ssize_t n) {
  for (py::ssize_t i = 0; i < n; ++i) {
    if (!std::isfinite(p[i])) return false;
  }
  return true;
}
inline bool all_finite(std::initializer_list<double> values) {
  for (double v : values) {
    if (!std::isfinite(v)) return false;
  }
  return true;
}

// Python's min and max of two floats (the first argument unless the second compares better).
inline double py_min(double a, double b) { return b < a ? b : a; }
inline double py_max(double a, double b) { return b > a ? b : a; }

// A Heightfield's grid (sim.terrain): heights (ny, nx) row-major, origin and resolution, and
// its queries in the Python code's float arithmetic.
struct Field {
  const double* H = nullptr;
  long ny = 0, nx = 0;
  double ox = 0.0, oy = 0.0, res = 1.0;

  // Heightfield.height_at (and its numba twin for arrays): the height of the triangle under
  // (x, y), the point clamped onto the grid; throws on a NaN as Python's int() does.
  double height(double x, double y) const {
    Cell c = cell(x, y);
    return c.z;
  }
  // Heightfield.ground_at: (normal x, y, z, height) under (x, y).
  void ground(double x, double y, double* out) const {
    Cell c = cell(x, y);
    const double gx = c.gx * (c.u == c.uc ? 1.0 : 0.0) / res;
    const double gy = c.gy * (c.v == c.vc ? 1.0 : 0.0) / res;
    const double norm = std::sqrt(gx * gx + gy * gy + 1.0);
    out[0] = -gx / norm;
    out[1] = -gy / norm;
    out[2] = 1.0 / norm;
    out[3] = c.z;
  }

 private:
  struct Cell {
    double u, v, uc, vc, gx, gy, z;
  };
  Cell cell(double x, double y) const {
    Cell c;
    c.u = (x - ox) / res;
    c.v = (y - oy) / res;
    c.uc = py_min(py_max(c.u, 0.0), nx - 1.0);
    c.vc = py_min(py_max(c.v, 0.0), ny - 1.0);
    if (std::isnan(c.uc) || std::isnan(c.vc)) {
      throw std::invalid_argument("cannot convert float NaN to integer");
    }
    const long iu = static_cast<long>(c.uc), iv = static_cast<long>(c.vc);
    const long i = iu < nx - 2 ? iu : nx - 2;
    const long j = iv < ny - 2 ? iv : ny - 2;
    const double fu = c.uc - static_cast<double>(i), fv = c.vc - static_cast<double>(j);
    const double h00 = H[j * nx + i], h11 = H[(j + 1) * nx + i + 1];
    if (fu >= fv) {
      const double h01 = H[j * nx + i + 1];
      c.gx = h01 - h00;
      c.gy = h11 - h01;
      c.z = h00 + (h01 - h00) * fu + (h11 - h01) * fv;
    } else {
      const double h10 = H[(j + 1) * nx + i];
      c.gx = h11 - h10;
      c.gy = h10 - h00;
      c.z = h00 + (h10 - h00) * fv + (h11 - h10) * fu;
    }
    return c;
  }
};

// The Field of a heights array (C-contiguous float64, at least 2 x 2), kept alive by `keep`.
Field field_of(const py::array& heights, double ox, double oy, double res);

// Wall time since t0 [s].
inline double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// stack.cpp's kernels, for wbc_front.cpp's tick: the swing references (4 feet, (4, 3)
// outputs) and the rotation of roll, pitch, yaw.
void swing_refs(const double* phase, double duty, double swing_time, const double* liftoff,
                const double* footholds, double base_z, double clearance,
                double max_apex_below_hip, double* pos, double* vel, double* acc);
void rot_from_rpy(const double* rpy, double* R);

void bind_wbc_front(py::module_& mod);
void bind_world(py::module_& mod);
void bind_stack(py::module_& mod);
void bind_mpc(py::module_& mod);
void bind_course(py::module_& mod);
void bind_search(py::module_& mod);
void bind_stability(py::module_& mod);
void bind_feasible(py::module_& mod);
void bind_guards(py::module_& mod);
void bind_nominal(py::module_& mod);
void bind_tick(py::module_& mod);
void bind_episode(py::module_& mod);

}  // namespace native

namespace pybind11::detail {

template <typename T>
struct type_caster<native::In<T>> {
  PYBIND11_TYPE_CASTER(native::In<T>, const_name("numpy.ndarray"));

  bool load(handle src, bool convert) {
    constexpr int kType = std::is_same_v<T, bool> ? npy_api::NPY_BOOL_ : npy_api::NPY_DOUBLE_;
    constexpr int kFlags = npy_api::NPY_ARRAY_C_CONTIGUOUS_ | npy_api::NPY_ARRAY_ALIGNED_;
    if (npy_api::get().PyArray_Check_(src.ptr())) {
      const PyArray_Proxy* p = array_proxy(src.ptr());
      const PyArrayDescr_Proxy* d = array_descriptor_proxy(p->descr);
      if (d->type_num == kType && d->byteorder != '>' && (p->flags & kFlags) == kFlags) {
        ssize_t n = 1;
        for (int i = 0; i < p->nd; ++i) n *= p->dimensions[i];
        value.keep = reinterpret_borrow<object>(src);
        value.data = reinterpret_cast<const T*>(p->data);
        value.size = n;
        value.nd = p->nd;
        value.dim0 = p->nd > 0 ? p->dimensions[0] : 0;
        value.dim1 = p->nd > 1 ? p->dimensions[1] : 0;
        return true;
      }
    }
    if (!convert) return false;
    auto arr = array_t<T, array::c_style | array::forcecast>::ensure(src);
    if (!arr) {
      PyErr_Clear();
      return false;
    }
    value.data = arr.data();
    value.size = arr.size();
    value.nd = static_cast<int>(arr.ndim());
    value.dim0 = arr.ndim() > 0 ? arr.shape(0) : 0;
    value.dim1 = arr.ndim() > 1 ? arr.shape(1) : 0;
    value.keep = std::move(arr);
    return true;
  }
};

}  // namespace pybind11::detail
