// controllers.stack.LocomotionStack's nominal tick in one compiled call (two on an MPC tick), bit for bit its Python (sim/native/README.md): the fault detector's residual of the
// last tick, the gait's phase and contact, the lift-off points, the body reference
// (reference.hpp), the MPC force of this tick, the whole-body tick (wbc_front.hpp: swing
// references, compute, clamped torques) and the detector's record.
//
// On an MPC tick it hands the MPC's inputs (LocomotionStack._run_mpc's) to the stack, which
// solves, and finishes the tick on the plan. What it does not do, it hands back untouched: a
// tick on which the detector judges (a residual above r_min, a run of fault ticks, a contact
// other than a foot) and the three-legged mode, which the stack checks before calling.
// tick.cpp binds it; episode.cpp drives it tick after tick between two planner calls.
#pragma once

#include <array>
#include <chrono>
#include <cmath>

#include "reference.hpp"
#include "wbc_front.hpp"

namespace native {

// A periodic gait's schedule (controllers.gait.Gait).
struct Schedule {
  double period, duty, offsets[4];

  // Gait.phase: np.mod(t / period + offsets, 1.0)
  void phase(double t, double* ph) const {
    const double c = t / period;
    for (int i = 0; i < 4; ++i) ph[i] = py_mod(c + offsets[i], 1.0);
  }
  double swing_time() const { return (1.0 - duty) * period; }
};

inline Schedule schedule_of(const py::object& gait) {
  Schedule s{};
  s.period = gait.attr("period").cast<double>();
  s.duty = gait.attr("duty").cast<double>();
  const auto off = gait.attr("offsets").cast<std::array<double, 4>>();
  for (int i = 0; i < 4; ++i) s.offsets[i] = off[i];
  return s;
}

class NominalTick {
 public:
  // stack: the LocomotionStack (its gaits, buffers and configuration are read once here, and
  // it is not kept: the stack holds this object, and a cycle through a compiled object is
  // one Python's collector cannot see, which would keep every trial's stack alive).
  NominalTick(py::object stack, py::object front, py::object reference, py::list wbc_us,
              py::array liftoff, py::array prev_contact, py::array residual)
      : keep_{front, reference, liftoff, prev_contact, residual}, wbc_us_(wbc_us) {
    front_ = &front.cast<Front&>();
    ref_ = &reference.cast<Reference&>();
    if (!front_->detector_bound()) throw std::invalid_argument("the front has no detector");
    const py::object cfg = stack.attr("cfg");
    gait_ = schedule_of(stack.attr("gait"));
    stand_ = schedule_of(stack.attr("stand"));
    gait_is_stand_ = stack.attr("gait").is(stack.attr("stand"));
    stand_time_ = cfg.attr("stand_time").cast<double>();
    mpc_every_ = cfg.attr("mpc_every").cast<long>();
    horizon_ = cfg.attr("mpc").attr("horizon").cast<long>();
    mpc_hold_ = cfg.attr("mpc_hold").cast<long>();
    const py::object sw = cfg.attr("swing");
    clearance_ = sw.attr("clearance").cast<double>();
    max_apex_ = sw.attr("max_apex_below_hip").cast<double>();
    dt_ = stack.attr("dt").cast<double>();
    foot_radius_ = stack.attr("foot_radius").cast<double>();
    gravity_ = py::module_::import("controllers.stack").attr("GRAVITY").cast<double>();
    mass_g_ = stack.attr("mass").cast<double>() * gravity_;  // Python float arithmetic
    mpc_dt_ = cfg.attr("mpc").attr("dt").cast<double>();
    liftoff_ = bound(liftoff, 12, "liftoff");
    if (!(prev_contact.dtype().is(py::dtype::of<bool>()) &&
          (prev_contact.flags() & py::array::c_style) && prev_contact.size() == 4 &&
          prev_contact.writeable())) {
      throw std::invalid_argument("prev_contact: not a writeable C-contiguous bool array of 4");
    }
    prev_contact_ = static_cast<bool*>(prev_contact.request().ptr);
    residual_ = bound(residual, 12, "residual");
    tau_max_ = bound(stack.attr("tau_max").cast<py::array>(), 12, "tau_max");
    keep_tau_max_ = stack.attr("tau_max");
  }

  // The tick: the clamped torques, None when the WBC failed (the stack's fallback follows),
  // False when the detector judges this tick (nothing was changed but its running maxima,
  // which the Python path's residual updates to the same values). On an MPC tick
  // (`mpc_due`) it stops after the body reference and gives the MPC's inputs (x0, x_ref,
  // feet, contact, as LocomotionStack._run_mpc builds them); the stack solves and calls
  // `finish`. forces_horizon None: no MPC plan yet.
  py::object tick(const py::object& state, const DIn& footholds_a, double vx, double vy,
                  double yaw_rate, bool have, bool prev_feet_only, bool running, bool mpc_due,
                  const py::object& forces_horizon, long since_plan, long mpc_bad,
                  const DIn& wbc_tau_max_a) {
    const double t = state.attr(s_t).cast<double>();
    const DIn v_a = cast_in(state.attr(s_v_pin));
    const double* v = in(v_a, NV, "v_pin");
    const bool feet_only = !state.attr(s_nonfoot).cast<bool>();
    if (have) {  // ActuatorFaultDetector.observe
      if (!(feet_only && prev_feet_only) || running) return py::bool_(false);
      const DIn ff_a = cast_in(state.attr(s_foot_force));
      if (front_->residual_raw(v, in(ff_a, 12, "foot_force"), residual_)) {
        return py::bool_(false);
      }
    }
    state_ = state;
    footholds_ = footholds_a;
    const double* fh = in(footholds_, 12, "footholds");
    foot_pos_ = cast_in(state.attr(s_foot_pos));
    const double* foot_pos = in(foot_pos_, 12, "foot_pos");
    // _gait_at, Gait.phase, the contact and the lift-off points
    const bool standing = t < stand_time_;
    g_ = standing ? &stand_ : &gait_;
    g_->phase(standing ? t : t - stand_time_, phase_);
    for (int i = 0; i < 4; ++i) {
      contact_[i] = phase_[i] < g_->duty;
      if (prev_contact_[i] && !contact_[i]) {
        for (int j = 0; j < 3; ++j) liftoff_[3 * i + j] = foot_pos[3 * i + j];
      }
      prev_contact_[i] = contact_[i];
    }
    if (standing && !gait_is_stand_) vx = vy = yaw_rate = 0.0;  // Command()
    const DIn com_a = cast_in(state.attr(s_com));
    const DIn rpy_a = cast_in(state.attr(s_rpy));
    const double* rpy_now = in(rpy_a, 3, "rpy");
    auto t0 = std::chrono::steady_clock::now();
    ref_->update_raw(dt_, in(com_a, 3, "com"), rpy_now[2], vx, vy, yaw_rate, fh, foot_radius_,
                     pos_, vel_, rpy_, omega_);
    reference_s_ += seconds_since(t0);
    if (mpc_due) return mpc_inputs(t, state, rpy_now, in(com_a, 3, "com"), fh, foot_pos);
    return finish(forces_horizon, since_plan, mpc_bad, wbc_tau_max_a);
  }

  // The rest of a tick `tick` began: _current_forces (the stack counts the fallback tick of
  // a failed MPC), the WBC tick and the detector's record; as `tick` returns.
  py::object finish(const py::object& forces_horizon, long since_plan, long mpc_bad,
                    const DIn& wbc_tau_max_a) {
    if (!state_) throw std::runtime_error("finish: no tick begun");
    const py::object state = std::move(state_);
    state_ = py::object();
    double forces[12];
    if (forces_horizon.is_none() || mpc_bad > mpc_hold_) {  // "mpc_static"
      int n_st = 0;
      for (int i = 0; i < 4; ++i) n_st += contact_[i] ? 1 : 0;
      for (int k = 0; k < 12; ++k) forces[k] = 0.0;
      if (n_st) {
        for (int i = 0; i < 4; ++i) {
          if (contact_[i]) forces[3 * i + 2] = mass_g_ / n_st;
        }
      }
    } else {
      const DIn fh_a = cast_in(forces_horizon);
      const long k = std::min(since_plan / mpc_every_, horizon_ - 1);
      const double* f = in(fh_a, 12 * horizon_, "forces_horizon") + 12 * k;
      for (int i = 0; i < 4; ++i) {
        const double c = contact_[i] ? 1.0 : 0.0;
        for (int j = 0; j < 3; ++j) forces[3 * i + j] = f[3 * i + j] * c;
      }
    }
    const DIn v_a = cast_in(state.attr(s_v_pin));
    const double* v = in(v_a, NV, "v_pin");
    const DIn q_pin_a = cast_in(state.attr(s_q_pin));
    const DIn R_a = cast_in(state.attr(s_R));
    const DIn base_a = cast_in(state.attr(s_pos));
    alignas(64) double tau[12];
    bool ok = false;
    double seconds = 0.0, solve_s = 0.0;
    const auto t0 = std::chrono::steady_clock::now();
    front_->tick_raw(in(q_pin_a, NV + 1, "q_pin"), v, in(R_a, 9, "R"),
                     in(foot_pos_, 12, "foot_pos"), contact_, forces, pos_, vel_, rpy_, omega_,
                     phase_, g_->duty, g_->swing_time(), liftoff_,
                     in(footholds_, 12, "footholds"), in(base_a, 3, "pos")[2], clearance_,
                     max_apex_, in(wbc_tau_max_a, 12, "wbc tau_max"), tau_max_, tau, &ok,
                     &seconds, &solve_s);
    swing_s_ += seconds_since(t0) - seconds;
    wbc_s_ += seconds;
    solve_s_ += solve_s;
    append(wbc_us_.ptr(), seconds * 1e6);
    if (!ok) return py::none();
    const DIn q_a = cast_in(state.attr(s_q));
    front_->record_raw(v, tau, in(q_a, 12, "q"));
    py::array_t<double> out(12);
    std::copy(tau, tau + 12, out.mutable_data());
    return out;
  }

 // LocomotionStack.timing before the three-legged walk: (contact, time to touchdown) at t,
 // the gait's, or during the stand the stand's contact and the times to the gait's first
 // touchdowns.
 py::tuple timing(double t) const {
   const bool standing = t < stand_time_;
   const Schedule& g = standing ? stand_ : gait_;
   double ph[4];
   g.phase(standing ? t : t - stand_time_, ph);
   py::array_t<bool> contact(4);
   py::array_t<double> ttd(4);
   bool* c = contact.mutable_data();
   double* d = ttd.mutable_data();
   for (int i = 0; i < 4; ++i) {
     c[i] = ph[i] < g.duty;
     d[i] = (1.0 - ph[i]) * g.period;  // Gait.time_to_touchdown
   }
   if (standing || gait_is_stand_) {  // np.full(4, stand_time - t) + gait.time_to_touchdown(0)
     double ph0[4];
     gait_.phase(0.0, ph0);
     for (int i = 0; i < 4; ++i) d[i] = (stand_time_ - t) + (1.0 - ph0[i]) * gait_.period;
   }
   return py::make_tuple(contact, ttd);
 }

 // Wall time [s] in the body reference, the swing references with the WBC call, the WBC's
 // compute and the solve within it, summed over the ticks (bench.perf's breakdown).
 py::tuple clock() const { return py::make_tuple(reference_s_, swing_s_, wbc_s_, solve_s_); }

 private:
  // LocomotionStack._run_mpc's inputs: x0 = [rpy, com, omega, vel, -g]; BodyTarget.horizon;
  // _contact_table (the stand's schedule before stand_time, the gait's after); the lever
  // arms (a foot in stance keeps its position until it lifts off, then its foothold).
  py::tuple mpc_inputs(double t, const py::object& state, const double* rpy, const double* com,
                       const double* fh, const double* foot_pos) {
    const long n = horizon_;
    const DIn omega_a = cast_in(state.attr(s_omega));
    const DIn vel_a = cast_in(state.attr(s_vel));
    const double* om = in(omega_a, 3, "omega");
    const double* vl = in(vel_a, 3, "vel");
    py::array_t<double> x0(13);
    double* x = x0.mutable_data();
    for (int j = 0; j < 3; ++j) {
      x[j] = rpy[j];
      x[3 + j] = com[j];
      x[6 + j] = om[j];
      x[9 + j] = vl[j];
    }
    x[12] = -gravity_;
    py::array_t<double> x_ref({n, 12L});
    double* xr = x_ref.mutable_data();
    py::array_t<bool> con_a({n, 4L});
    bool* con = con_a.mutable_data();
    for (long k = 0; k < n; ++k) {
      const double kk = mpc_dt_ * static_cast<double>(k + 1);
      double* row = xr + 12 * k;
      row[0] = rpy_[0];
      row[1] = rpy_[1];
      row[2] = rpy_[2] + omega_[2] * kk;
      for (int j = 0; j < 3; ++j) {
        row[3 + j] = pos_[j] + kk * vel_[j];
        row[6 + j] = omega_[j];
        row[9 + j] = vel_[j];
      }
      const double tk = t + mpc_dt_ * static_cast<double>(k);
      const bool walking = !(tk < stand_time_);
      const Schedule& g = walking ? gait_ : stand_;
      const double c = (walking ? tk - stand_time_ : tk) / g.period;
      for (int i = 0; i < 4; ++i) con[4 * k + i] = py_mod(c + g.offsets[i], 1.0) < g.duty;
    }
    py::array_t<double> feet_a({n, 4L, 3L});
    double* feet = feet_a.mutable_data();
    bool planned[4];
    for (int i = 0; i < 4; ++i) planned[i] = !con[i];
    for (long k = 0; k < n; ++k) {
      for (int i = 0; i < 4; ++i) {
        if (k > 0 && con[4 * (k - 1) + i] && !con[4 * k + i]) planned[i] = true;
        const double* src = planned[i] ? fh + 3 * i : foot_pos + 3 * i;
        for (int j = 0; j < 3; ++j) feet[12 * k + 3 * i + j] = src[j];
      }
    }
    return py::make_tuple(x0, x_ref, feet_a, con_a);
  }

  static DIn cast_in(const py::object& o) { return o.cast<DIn>(); }

  static void append(PyObject* list, double value) {
    PyObject* f = PyFloat_FromDouble(value);
    if (f == nullptr) throw py::error_already_set();
    const int rc = PyList_Append(list, f);
    Py_DECREF(f);
    if (rc != 0) throw py::error_already_set();
  }

  std::array<py::object, 5> keep_;
  py::object keep_tau_max_;
  py::list wbc_us_;
  Front* front_ = nullptr;
  Reference* ref_ = nullptr;
  Schedule gait_{}, stand_{};
  bool gait_is_stand_ = false;
  double stand_time_ = 0.0, clearance_ = 0.0, max_apex_ = 0.0, dt_ = 0.0, foot_radius_ = 0.0,
         mass_g_ = 0.0;
  long mpc_every_ = 1, horizon_ = 1, mpc_hold_ = 0;
  double *liftoff_ = nullptr, *residual_ = nullptr, *tau_max_ = nullptr;
  bool* prev_contact_ = nullptr;
  double gravity_ = 0.0, mpc_dt_ = 0.0;
  // the tick begun: its state, footholds, feet, schedule, phase, contact and body target
  py::object state_;
  DIn footholds_, foot_pos_;
  const Schedule* g_ = nullptr;
  double phase_[4] = {0.0, 0.0, 0.0, 0.0};
  bool contact_[4] = {true, true, true, true};
  double pos_[3] = {0.0, 0.0, 0.0}, vel_[3] = {0.0, 0.0, 0.0}, rpy_[3] = {0.0, 0.0, 0.0},
         omega_[3] = {0.0, 0.0, 0.0};
  double reference_s_ = 0.0, swing_s_ = 0.0, wbc_s_ = 0.0, solve_s_ = 0.0;
  const py::str s_t{"t"}, s_v_pin{"v_pin"}, s_nonfoot{"nonfoot_contact"},
      s_foot_force{"foot_force"}, s_foot_pos{"foot_pos"}, s_com{"com"}, s_rpy{"rpy"},
      s_q_pin{"q_pin"}, s_R{"R"}, s_pos{"pos"}, s_q{"q"}, s_omega{"omega"}, s_vel{"vel"};
};


}  // namespace native
