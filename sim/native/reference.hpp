// controllers.reference.BodyReference.update, compiled (the class behind sim.native's
// Reference): stack.cpp binds it, tick.cpp calls it from the stack's compiled nominal tick.
// Python's float arithmetic in the order written, its min / max / float % rules, libm's cos
// and sin, numpy's pairwise sums and BLAS ddot; np.hypot / np.arctan as libm's hypot / atan
// where sim.native.libm_is_numpys() finds them equal, else called in numpy itself.
#pragma once

#include <cmath>

#include "native.hpp"

namespace native {

// Python's float %: fmod, then moved into the divisor's sign.
inline double py_mod(double x, double y) {
  double mod = std::fmod(x, y);
  if (mod != 0.0) {
    if ((y < 0.0) != (mod < 0.0)) mod += y;
  } else {
    mod = std::copysign(0.0, y);
  }
  return mod;
}

// numpy's add.reduce of four strided doubles.
inline double sum4(const double* a, int stride) {
  double res = 0.0;
  for (int i = 0; i < 4; ++i) res += a[i * stride];
  return res;
}

inline py::array_t<double> vec3(double a, double b, double c) {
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
            double max_pitch, double max_accel, double max_yaw_accel, bool libm)
      : com_height_(com_height), max_lead_(max_lead), max_yaw_lead_(max_yaw_lead),
        terrain_filter_(terrain_filter), max_pitch_(max_pitch), max_accel_(max_accel),
        max_yaw_accel_(max_yaw_accel), libm_(libm) {
    py::module_ np = py::module_::import("numpy");
    hypot_ = np.attr("hypot");
    arctan_ = np.attr("arctan");
    ddot_ = blas().ddot;
  }

  // BodyReference.update: (pos, vel, rpy, omega) of the target.
  py::tuple update(double dt, const DIn& com_a, double yaw, double cmd_vx, double cmd_vy,
                   double cmd_yaw_rate, const DIn& footholds_a, double foot_radius) {
    double pos[3], vel[3], rpy[3], omega[3];
    update_raw(dt, in(com_a, 3, "com"), yaw, cmd_vx, cmd_vy, cmd_yaw_rate,
               in(footholds_a, 12, "footholds"), foot_radius, pos, vel, rpy, omega);
    return py::make_tuple(vec3(pos[0], pos[1], pos[2]), vec3(vel[0], vel[1], vel[2]),
                          vec3(rpy[0], rpy[1], rpy[2]), vec3(omega[0], omega[1], omega[2]));
  }

  // `update` on raw buffers: the target's position, velocity, rpy and angular velocity.
  void update_raw(double dt, const double* com, double yaw, double cmd_vx, double cmd_vy,
                  double cmd_yaw_rate, const double* fh, double foot_radius, double* pos,
                  double* vel, double* rpy, double* omega) {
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
    const double dist = libm_ ? std::hypot(lx, ly) : hypot_(lx, ly).cast<double>();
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
    const double atan = libm_ ? std::atan(slope_fwd) : arctan_(slope_fwd).cast<double>();
    const double pitch = py_min(max_pitch_, py_max(-max_pitch_, -atan));
    const double alpha = py_min(1.0, dt / terrain_filter_);
    ground_ += alpha * (ground - ground_);
    pitch_ += alpha * (pitch - pitch_);
    const double pz = ground_ + com_height_;
    pos_[0] = px;
    pos_[1] = py;
    pos_[2] = pz;
    pos[0] = px, pos[1] = py, pos[2] = pz;
    vel[0] = vx, vel[1] = vy, vel[2] = 0.0;
    rpy[0] = 0.0, rpy[1] = pitch_, rpy[2] = yaw_;
    omega[0] = 0.0, omega[1] = 0.0, omega[2] = yaw_rate_;
  }

 private:
  double com_height_, max_lead_, max_yaw_lead_, terrain_filter_, max_pitch_, max_accel_,
      max_yaw_accel_;
  bool libm_;  // numpy's hypot and arctan are libm's (sim.native.libm_is_numpys): call libm
  py::object hypot_, arctan_;
  ddot_t ddot_ = nullptr;
  bool started_ = false;
  double pos_[3] = {0.0, 0.0, 0.0};
  double yaw_ = 0.0, ground_ = 0.0, pitch_ = 0.0, yaw_rate_ = 0.0;
  double v_[2] = {0.0, 0.0};
};

}  // namespace native
