// What the compiled parts of sim.native share: array conversions and numpy's BLAS.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>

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

}  // namespace native
