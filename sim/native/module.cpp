// The sim.native extension module: numpy's BLAS, the WBC set-up, the world step.
#include <dlfcn.h>

#include "libs.hpp"

namespace native {

namespace {
Blas g_blas;
}

const Blas& blas() {
  if (g_blas.gemm == nullptr) {
    throw std::runtime_error("sim.native: init_blas was not called");
  }
  return g_blas;
}

void init_blas(const std::string& path) {
  void* lib = dlopen(path.c_str(), RTLD_NOW | RTLD_NOLOAD);
  if (lib == nullptr) {
    throw std::runtime_error("numpy's OpenBLAS is not loaded: " + path);
  }
  auto gemm = reinterpret_cast<gemm_t>(dlsym(lib, "scipy_cblas_dgemm64_"));
  auto gemv = reinterpret_cast<gemv_t>(dlsym(lib, "scipy_cblas_dgemv64_"));
  auto ddot = reinterpret_cast<ddot_t>(dlsym(lib, "scipy_cblas_ddot64_"));
  if (gemm == nullptr || gemv == nullptr || ddot == nullptr) {
    throw std::runtime_error("scipy_cblas_dgemm64_ / dgemv64_ / ddot64_ not found in " + path);
  }
  g_blas = Blas{gemm, gemv, ddot};
}

Field field_of(const py::array& heights, double ox, double oy, double res) {
  const bool ok = heights.dtype().is(py::dtype::of<double>()) && heights.ndim() == 2 &&
                  (heights.flags() & py::array::c_style) && heights.shape(0) >= 2 &&
                  heights.shape(1) >= 2;
  if (!ok) throw std::invalid_argument("heights: a C-contiguous float64 (ny, nx) array");
  return Field{static_cast<const double*>(heights.data()), static_cast<long>(heights.shape(0)),
               static_cast<long>(heights.shape(1)), ox, oy, res};
}

void* loaded_symbol(const std::string& library, const char* name) {
  void* lib = dlopen(library.c_str(), RTLD_NOW | RTLD_NOLOAD);
  if (lib == nullptr) throw std::runtime_error("not loaded: " + library);
  void* sym = dlsym(lib, name);
  if (sym == nullptr) throw std::runtime_error(std::string(name) + " not found in " + library);
  return sym;
}

}  // namespace native

PYBIND11_MODULE(_native, mod) {
  mod.doc() = "Compiled parts of the control loop, bit for bit their Python (sim.native).";
  mod.def("init_blas", &native::init_blas, "Find numpy's dgemm / dgemv / ddot in the library at PATH.");
  native::bind_wbc_front(mod);
  native::bind_world(mod);
  native::bind_stack(mod);
  native::bind_mpc(mod);
  native::bind_course(mod);
  native::bind_search(mod);
  native::bind_stability(mod);
  native::bind_feasible(mod);
  native::bind_guards(mod);
  native::bind_nominal(mod);
  native::bind_tick(mod);
  native::bind_episode(mod);
}
