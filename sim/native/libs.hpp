// The C interfaces of the solver libraries the module calls in the Python packages' own
// shared objects (DAQP 0.11, quadprog 0.1.14: constraints.txt pins both), and the Pinocchio
// objects of the Python side taken from their Boost.Python wrappers.
#pragma once

#include <string>
#include <vector>

#include <boost/python.hpp>

#include "native.hpp"

namespace native {

// DAQP 0.11's C interface (api.h / types.h): the problem, settings and result of
// daqp_quadprog, field for field.
struct DaqpProblem {
  int n, m, ms;
  double *H, *f, *A, *bupper, *blower;
  int* sense;
  int* break_points;
  int nh;
  int problem_type;
};
struct DaqpSettings {
  double primal_tol, dual_tol, zero_tol, pivot_tol, progress_tol;
  int cycle_tol, iter_limit;
  double fval_bound, eps_prox, eta_prox, rho_soft, rel_subopt, abs_subopt, sing_tol,
      refactor_tol, time_limit, w_soft;
  int eq_reduction, presolve;
};
struct DaqpResult {
  double *x, *lam;
  double fval, soft_slack;
  int exitflag, iter, nodes;
  double solve_time, setup_time;
};
using daqp_quadprog_t = void (*)(DaqpResult*, DaqpProblem*, DaqpSettings*);

// DaqpSettings from a dict of daqp.solve's keyword names (controllers.hotqp.DAQP_SETTINGS).
inline DaqpSettings daqp_settings(const py::dict& s) {
  auto f = [&](const char* k) { return s[k].cast<double>(); };
  auto i = [&](const char* k) { return s[k].cast<int>(); };
  return DaqpSettings{f("primal_tol"), f("dual_tol"), f("zero_tol"), f("pivot_tol"),
                      f("progress_tol"), i("cycle_tol"), i("iter_limit"), f("fval_bound"),
                      f("eps_prox"), f("eta_prox"), f("rho_soft"), f("rel_subopt"),
                      f("abs_subopt"), f("sing_tol"), f("refactor_tol"), f("time_limit"),
                      f("w_soft"), i("eq_reduction"), i("presolve")};
}

// quadprog's solver (0.1.14: solve.QP.c's C signature; the return value is its error code:
// 1 "constraints are inconsistent, no solution", 2 "matrix G is not positive definite").
using qpgen2_t = int (*)(double*, double*, int, double*, double*, double*, double*, double*, int,
                         int, int*, int*, int*, double*, int);

// quadprog.solve_qp's call of qpgen2_ on the arrays it hands it (G (n, n) and C (n, m) in
// Fortran order, a (n,), b (m,); qpgen2_ overwrites G): the error code; x and the
// iterations of the last call.
struct Quadprog {
  qpgen2_t qpgen2 = nullptr;
  std::vector<double> x, lagr, work;
  std::vector<int> iact;
  int iterations = 0;

  int solve(double* G, double* a, int n, double* C, double* b, int m, int meq) {
    x.assign(n, 0.0);
    lagr.assign(m, 0.0);
    iact.assign(m, 0);
    const int r = n < m ? n : m;
    work.assign(2 * n + 2 * m + r * (r + 5) / 2, 0.0);
    double crval = 0.0;
    int nact = 0;
    int iters[2] = {0, 0};
    const int ierr = qpgen2(G, a, n, x.data(), lagr.data(), &crval, C, b, m, meq, iact.data(),
                            &nact, iters, work.data(), 0);
    iterations = iters[0];
    return ierr;
  }
};

// A symbol of a library the Python side has loaded (by its path); throws naming both.
void* loaded_symbol(const std::string& library, const char* name);

// The C++ object behind a Boost.Python wrapper (a Pinocchio Model or Data).
template <class T>
T& unwrap(const py::object& h, const char* what) {
  namespace bp = boost::python;
  bp::object o(bp::handle<>(bp::borrowed(h.ptr())));
  bp::extract<T&> e(o);
  if (!e.check()) {
    throw std::invalid_argument(std::string("not a Pinocchio ") + what);
  }
  return e();
}

}  // namespace native
