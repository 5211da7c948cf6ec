// The stack's per-tick references, compiled, bit for bit their Python (sim/native/README.md):
// controllers.reference.BodyReference.update and the swing references of
// controllers.stack.LocomotionStack._wbc_reference (controllers.swing, controllers.gait).
//
// Python's float arithmetic is IEEE double arithmetic in the order written; Python's min and
// max are reproduced with their comparison (the first argument unless the second compares
// better), its % on floats with its sign rule, math.cos / sin / copysign are libm's. numpy's
// sums of four numbers are its pairwise sum (sequential below eight), its 1-D products its
// BLAS ddot, and np.hypot / np.arctan are libm's where numpy's are (reference.hpp).
#include <cmath>

#include "reference.hpp"

namespace native {
namespace {

// The swing part of LocomotionStack._wbc_reference for a gait with duty < 1 and a swing foot:
// Gait.swing_progress_of, swing_apex (with the hip height) and swing_reference's _swing.
py::tuple swing(const DIn& phase_a, double duty, double swing_time, const DIn& liftoff_a,
                const DIn& footholds_a, double base_z, double clearance,
                double max_apex_below_hip) {
  py::array_t<double> pos_a({4, 3}), vel_a({4, 3}), acc_a({4, 3});
  swing_refs(in(phase_a, 4, "phase"), duty, swing_time, in(liftoff_a, 12, "liftoff"),
             in(footholds_a, 12, "footholds"), base_z, clearance, max_apex_below_hip,
             pos_a.mutable_data(), vel_a.mutable_data(), acc_a.mutable_data());
  return py::make_tuple(pos_a, vel_a, acc_a);
}

py::array_t<double> rpy_to_rot(const DIn& rpy_a) {
  py::array_t<double> R({3, 3});
  rot_from_rpy(in(rpy_a, 3, "rpy"), R.mutable_data());
  return R;
}

}  // namespace

void swing_refs(const double* ph, double duty, double swing_time, const double* p0,
                const double* pf, double base_z, double clearance, double max_apex_below_hip,
                double* pos, double* vel, double* acc) {
  const double r = 1.0 / swing_time;
  const double rz = 2.0 / swing_time;
  const double hip = base_z - max_apex_below_hip;
  for (int i = 0; i < 4; ++i) {
    const double s = ph[i] >= duty ? (ph[i] - duty) / (1.0 - duty) : 0.0;
    const double ax = p0[3 * i], ay = p0[3 * i + 1], az = p0[3 * i + 2];
    const double bx = pf[3 * i], by = pf[3 * i + 1], bz = pf[3 * i + 2];
    // swing_apex: np.maximum / np.minimum (NaN-propagating)
    const double top = (az != az || bz != bz) ? NAN : (az > bz ? az : bz);
    double apex = top + clearance;
    apex = (apex != apex || hip != hip) ? NAN : (apex < hip ? apex : hip);
    const double floor = top + 0.02;
    apex = (apex != apex || floor != floor) ? NAN : (apex > floor ? apex : floor);
    // controllers.swing._swing (numba's min / max)
    const double S = std::fmin(1.0, std::fmax(0.0, s));
    double Sz, z0, dz;
    if (S < 0.5) {
      Sz = 2.0 * S - 0.0;
      z0 = az;
      dz = apex - az;
    } else {
      Sz = 2.0 * S - 1.0;
      z0 = apex;
      dz = bz - apex;
    }
    const double dx = bx - ax, dy = by - ay;
    const double b = (3.0 - 2.0 * S) * S * S;
    const double w = 6.0 * S * (1.0 - S);
    const double cc = 6.0 - 12.0 * S;
    const double drx = dx * r, dry = dy * r, drz = dz * rz;
    pos[3 * i] = ax + b * dx;
    pos[3 * i + 1] = ay + b * dy;
    pos[3 * i + 2] = z0 + (3.0 - 2.0 * Sz) * Sz * Sz * dz;
    vel[3 * i] = w * drx;
    vel[3 * i + 1] = w * dry;
    vel[3 * i + 2] = (6.0 * Sz * (1.0 - Sz)) * drz;
    acc[3 * i] = cc * drx * r;
    acc[3 * i + 1] = cc * dry * r;
    acc[3 * i + 2] = (6.0 - 12.0 * Sz) * drz * rz;
  }
}

// sim.state.rpy_to_rot
void rot_from_rpy(const double* rpy, double* m) {
  const double cr = std::cos(rpy[0]), sr = std::sin(rpy[0]), cp = std::cos(rpy[1]),
               sp = std::sin(rpy[1]);
  const double cy = std::cos(rpy[2]), sy = std::sin(rpy[2]);
  m[0] = cy * cp;
  m[1] = cy * sp * sr - sy * cr;
  m[2] = cy * sp * cr + sy * sr;
  m[3] = sy * cp;
  m[4] = sy * sp * sr + cy * cr;
  m[5] = sy * sp * cr - cy * sr;
  m[6] = -sp;
  m[7] = cp * sr;
  m[8] = cp * cr;
}

void bind_stack(py::module_& mod) {
  py::class_<Reference>(mod, "Reference")
      .def(py::init<double, double, double, double, double, double, double, bool>())
      .def("update", &Reference::update);
  mod.def("swing", &swing);
  mod.def("rpy_to_rot", &rpy_to_rot);
}

}  // namespace native
