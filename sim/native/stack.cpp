// The stack's per-tick references, compiled, bit for bit their Python (sim/native/README.md):
// controllers.reference.BodyReference.update and the swing references of
// controllers.stack.LocomotionStack._wbc_reference (controllers.swing, controllers.gait).
//
// Python's float arithmetic is IEEE double arithmetic in the order written; Python's min and
// max are reproduced with their comparison (the first argument unless the second compares
// better), its % on floats with its sign rule, math.cos / sin / copysign are libm's. numpy's
// sums of four numbers are its pairwise sum (sequential below eight), its 1-D products its
// BLAS ddot, and np.hypot / np.arctan are called in numpy itself (its loops may not be libm).
#include <cmath>

#include "native.hpp"

namespace native {
namespace {

// Python's float %: fmod, then moved into the divisor's sign.
double py_mod(double x, double y) {
  double mod = std::fmod(x, y);
  if (mod != 0.0) {
    if ((y < 0.0) != (mod < 0.0)) mod += y;
  } else {
    mod = std::copysign(0.0, y);
  }
  return mod;
}

// numpy's add.reduce of four strided doubles.
double sum4(const double* a, int stride) {
  double res = 0.0;
  for (int i = 0; i < 4; ++i) res += a[i * stride];
  return res;
}

py::array_t<double> vec3(double a, double b, double c) {
  py::array_t<double> out(3);
  double* p = out.mutable_data();
  p[0] = a;
  p[1] = b;
  p[2] = c;
  return out;
}

class Reference {
 public:
  Reference(double com_height, double max_lead, double max_yaw_lead, double terrain_filter,
            double max_pitch, double max_accel, double max_yaw_accel)
      : com_height_(com_height), max_lead_(max_lead), max_yaw_lead_(max_yaw_lead),
        terrain_filter_(terrain_filter), max_pitch_(max_pitch), max_accel_(max_accel),
        max_yaw_accel_(max_yaw_accel) {
    py::module_ np = py::module_::import("numpy");
    hypot_ = np.attr("hypot");
    arctan_ = np.attr("arctan");
    ddot_ = blas().ddot;
  }

  // BodyReference.update: (pos, vel, rpy, omega) of the target.
  py::tuple update(double dt, const DIn& com_a, double yaw, double cmd_vx, double cmd_vy,
                   double cmd_yaw_rate, const DIn& footholds_a, double foot_radius) {
    const double* com = in(com_a, 3, "com");
    const double* fh = in(footholds_a, 12, "footholds");
    if (!started_) {  // reset(com, yaw, float(np.mean(footholds[:, 2]) - foot_radius))
      pos_[0] = com[0];
      pos_[1] = com[1];
      pos_[2] = com[2];
      yaw_ = yaw;
      ground_ = sum4(fh + 2, 3) / 4.0 - foot_radius;
      pitch_ = 0.0;
      v_[0] = v_[1] = 0.0;
      yaw_rate_ = 0.0;
      started_ = true;
    }
    const double a = max_accel_ * dt;
    double v0 = v_[0], v1 = v_[1];
    v0 += py_min(a, py_max(-a, cmd_vx - v0));
    v1 += py_min(a, py_max(-a, cmd_vy - v1));
    v_[0] = v0;
    v_[1] = v1;
    const double aw = max_yaw_accel_ * dt;
    yaw_rate_ += py_min(aw, py_max(-aw, cmd_yaw_rate - yaw_rate_));
    yaw_ += yaw_rate_ * dt;
    const double lead_yaw = py_mod(yaw_ - yaw + M_PI, 2 * M_PI) - M_PI;  // reference._wrap
    if (std::fabs(lead_yaw) > max_yaw_lead_) {
      yaw_ = yaw + std::copysign(max_yaw_lead_, lead_yaw);
    }
    const double c = std::cos(yaw_), s = std::sin(yaw_);
    const double vx = c * v0 - s * v1, vy = s * v0 + c * v1;
    double px = pos_[0], py = pos_[1];
    const double cx = com[0], cy = com[1];
    px += vx * dt;
    py += vy * dt;
    const double lx = px - cx, ly = py - cy;
    const double dist = hypot_(lx, ly).cast<double>();
    if (dist > max_lead_) {
      px = cx + lx * (max_lead_ / dist);
      py = cy + ly * (max_lead_ / dist);
    }
    // ground slope along the heading: the least-squares line of foothold z
    const double z_mean = sum4(fh + 2, 3) * 0.25;
    const double ground = z_mean - foot_radius;
    double sx[4], dz[4];
    for (int i = 0; i < 4; ++i) sx[i] = fh[3 * i] * c + fh[3 * i + 1] * s;
    const double sx_mean = sum4(sx, 1) * 0.25;
    for (int i = 0; i < 4; ++i) sx[i] -= sx_mean;
    for (int i = 0; i < 4; ++i) dz[i] = fh[3 * i + 2] - z_mean;
    const double var = ddot_(4, sx, 1, sx, 1);
    const double slope_fwd = var > 1e-6 ? ddot_(4, sx, 1, dz, 1) / var : 0.0;
    const double pitch =
        py_min(max_pitch_, py_max(-max_pitch_, -arctan_(slope_fwd).cast<double>()));
    const double alpha = py_min(1.0, dt / terrain_filter_);
    ground_ += alpha * (ground - ground_);
    pitch_ += alpha * (pitch - pitch_);
    const double pz = ground_ + com_height_;
    pos_[0] = px;
    pos_[1] = py;
    pos_[2] = pz;
    return py::make_tuple(vec3(px, py, pz), vec3(vx, vy, 0.0), vec3(0.0, pitch_, yaw_),
                          vec3(0.0, 0.0, yaw_rate_));
  }

 private:
  double com_height_, max_lead_, max_yaw_lead_, terrain_filter_, max_pitch_, max_accel_,
      max_yaw_accel_;
  py::object hypot_, arctan_;
  ddot_t ddot_ = nullptr;
  bool started_ = false;
  double pos_[3] = {0.0, 0.0, 0.0};
  double yaw_ = 0.0, ground_ = 0.0, pitch_ = 0.0, yaw_rate_ = 0.0;
  double v_[2] = {0.0, 0.0};
};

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
      .def(py::init<double, double, double, double, double, double, double>())
      .def("update", &Reference::update);
  mod.def("swing", &swing);
  mod.def("rpy_to_rot", &rpy_to_rot);
}

}  // namespace native
