// episode.loop.Episode's ticks from a planner call up to the next one in one compiled call,
// bit for bit `Episode.step` called tick after tick (sim/native/README.md): the stack's
// compiled nominal tick (tick.hpp) with, on an MPC tick, the stack's own `_solve_mpc` called
// back between the tick's two halves, and on a tick the fault detector judges the rest of the
// stack's step called back (LocomotionStack.step and _judged), its bookkeeping
// (LocomotionStack._after_fast), the observers' on_step (a call back into Python), the
// world's step and state (world.hpp), the commanded course's advance (CommandCourse.advance:
// the same float arithmetic, libm's cos / sin as Python's math module calls them, a new
// vertex by the course's own method) and the terminations (Episode._check, with checks.hpp's
// fall and field tests and the episode's own `off_course` called back on its ticks).
//
// Every Python attribute a tick of `Episode.step` writes is written here too, tick by tick,
// so an observer called back sees the episode, the stack, its detector, the world and the
// course as the Python path leaves them. The caller (Episode._stretch) makes the tick's plan
// (Episode._head) and hands over only ticks the compiled parts cover: no planner call after
// the first, no friction patch, the stack's nominal mode, before the next fault event
// (FaultInjector.quiet_until); a tick whose whole-body QP fails comes back to it, and after a
// fault the detector found the stretch ends.
#include <chrono>
#include <cmath>

#include "checks.hpp"
#include "tick.hpp"
#include "world.hpp"

namespace native {
namespace {

// Attribute names, interned once (never freed: they outlive every call).
PyObject* name(const char* s) {
  PyObject* o = PyUnicode_InternFromString(s);
  if (o == nullptr) throw py::error_already_set();
  return o;
}

struct Names {
  PyObject *state = name("state"), *tick = name("tick"), *reason = name("reason"),
           *t = name("t"), *nonfoot = name("nonfoot_contact"), *footholds = name("_footholds"),
           *stack_tick = name("_tick"), *wbc_bad = name("_wbc_bad"),
           *last_tau = name("_last_tau"), *fallback = name("fallback_ticks"),
           *feet_only = name("_feet_only"), *det_t = name("_t"), *have = name("_have"),
           *diverged = name("diverged"), *impulse = name("terrain_impulse"), *x = name("_x"),
           *y = name("_y"), *yaw = name("_yaw"), *arc = name("_arc"),
           *since = name("_since_vertex"), *expected = name("expected_m"),
           *add_vertex = name("_add_vertex"), *solve_mpc = name("_solve_mpc"),
           *plan = name("_plan"), *plan_tick = name("_plan_tick"), *mpc_bad = name("_mpc_bad"),
           *forces_horizon = name("forces_horizon"), *off_course = name("off_course"),
           *judged = name("_judged"), *compiled = name("_compiled"), *running = name("_running");
};

const Names& names() {
  static const Names* n = new Names();
  return *n;
}

void set(PyObject* obj, PyObject* attr, PyObject* value) {  // steals `value`
  if (value == nullptr) throw py::error_already_set();
  const int rc = PyObject_SetAttr(obj, attr, value);
  Py_DECREF(value);
  if (rc != 0) throw py::error_already_set();
}

void set_float(PyObject* obj, PyObject* attr, double v) { set(obj, attr, PyFloat_FromDouble(v)); }

py::object get(PyObject* obj, PyObject* attr) {
  PyObject* v = PyObject_GetAttr(obj, attr);
  if (v == nullptr) throw py::error_already_set();
  return py::reinterpret_steal<py::object>(v);
}

long get_long(PyObject* obj, PyObject* attr) {
  const py::object v = get(obj, attr);
  const long x = PyLong_AsLong(v.ptr());
  if (x == -1 && PyErr_Occurred()) throw py::error_already_set();
  return x;
}

// Wall time [s] of the stretches' parts, summed over the process (bench.perf's breakdown):
// the stack's tick with its bookkeeping, the world's step, its state readout; and the ticks.
struct StretchClock {
  double stack = 0.0, world = 0.0, state = 0.0;
  long ticks = 0;
};
StretchClock g_clock;

// The commanded course's state (episode.course.CommandCourse), read at the start of a
// stretch, advanced here and written back every tick.
struct CourseState {
  double start_time, speed, dir, yaw_rate, spacing, x, y, yaw, arc, since;
};

}  // namespace

// Ticks of `ep` (an episode.loop.Episode) from its current one: at most `n`, fewer where it
// ends (its reason set) or a tick needs the Python path. The stack's MPC is due on its ticks
// that are a multiple of `mpc_every`; the episode's off-course test runs after the ticks that
// are a multiple of `course_every` (`off_course_on`: Limits.max_cross_track is set). The objects are the episode's own,
// passed in once per call (nothing is kept: a compiled object holding the episode would make
// a cycle Python's collector cannot see). Returns (ticks done, status): status 0 all done or
// the episode ended (or the stack left its compiled mode); 1: the next tick is the Python
// path's (the faults act on it: at or after `quiet_until`; nothing of it was done); 2: the
// next tick's whole-body QP failed (its stack part is done; the caller records the fallback
// and finishes the tick).
py::tuple run_ticks(const py::object& ep, const py::object& stack, const py::object& det,
                    const py::object& world, const py::object& course, const py::object& checks_o,
                    const py::object& forces_horizon, const py::object& wbc_tau_max,
                    const py::object& counters, double vx, double vy, double yaw_rate,
                    double dt, long n_ticks, long solver_failure_ticks, bool path_done,
                    double quiet_until, long mpc_every, long course_every, bool off_course_on,
                    long n) {
  const Names& nm = names();
  NominalTick& fast = stack.attr("_fast").cast<NominalTick&>();
  WorldStep& ws = world.attr("_native").cast<WorldStep&>();
  const Checks& checks = checks_o.cast<const Checks&>();
  PyObject* const e = ep.ptr();
  PyObject* const st = stack.ptr();
  PyObject* const dt_o = det.ptr();
  PyObject* const w = world.ptr();
  const py::object plan = ep.attr("plan");
  py::object horizon = forces_horizon;  // the stack's MPC plan's (a new one after a solve)
  const py::object footholds = plan.attr("footholds");
  const DIn fh = footholds.cast<DIn>();
  const DIn tau_max = wbc_tau_max.cast<DIn>();
  const py::object command = ep.attr("command");
  const py::object driven = ep.attr("driven");
  const py::object on_step = ep.attr("on_step");
  const bool observe = !on_step.is_none();
  py::object state = ep.attr("state");
  bool have = det.attr("_have").cast<bool>();
  bool feet_only = det.attr("_feet_only").cast<bool>();
  bool running = det.attr("_running").cast<bool>();
  long stack_tick = stack.attr("_tick").cast<long>();
  long since_plan = stack_tick - stack.attr("_plan_tick").cast<long>();
  long mpc_bad = stack.attr("_mpc_bad").cast<long>();
  long tick = ep.attr("tick").cast<long>();
  const bool track_load = world.attr("_track_load").cast<bool>();
  double impulse[4] = {0.0, 0.0, 0.0, 0.0};
  if (track_load) {
    const auto imp = world.attr("terrain_impulse").cast<std::array<double, 4>>();
    for (int k = 0; k < 4; ++k) impulse[k] = imp[k];
  }
  const bool walking_course = !course.is_none();
  CourseState cs{};
  if (walking_course) {
    cs = CourseState{course.attr("start_time").cast<double>(),
                     course.attr("speed").cast<double>(),
                     course.attr("_dir").cast<double>(),
                     course.attr("yaw_rate").cast<double>(),
                     course.attr("cfg").attr("vertex_spacing").cast<double>(),
                     course.attr("_x").cast<double>(),
                     course.attr("_y").cast<double>(),
                     course.attr("_yaw").cast<double>(),
                     course.attr("_arc").cast<double>(),
                     course.attr("_since_vertex").cast<double>()};
  }
  // the stack's MPC plan, as a call back into the stack left it
  auto read_plan = [&]() {
    const py::object sol = get(st, nm.plan);  // never None again once a plan was made
    horizon = sol.is_none() ? py::none() : get(sol.ptr(), nm.forces_horizon);
    since_plan = stack_tick - get_long(st, nm.plan_tick);
    mpc_bad = get_long(st, nm.mpc_bad);
  };
  bool first = true;
  for (long i = 0; i < n; ++i) {
    // the tick's time, read once; FaultInjector.apply leaves the torques alone before
    // quiet_until, after it the tick is the Python path's
    const auto t_obj = py::reinterpret_steal<py::object>(PyObject_GetAttr(state.ptr(), nm.t));
    if (!t_obj) throw py::error_already_set();
    const double t = PyFloat_AsDouble(t_obj.ptr());
    if (t == -1.0 && PyErr_Occurred()) throw py::error_already_set();
    if (!(t < quiet_until)) return py::make_tuple(i, 1);
    // LocomotionStack.step: the compiled nominal tick; on an MPC tick its first half, the
    // stack's _solve_mpc on the inputs it gives, then the second half with the new plan
    auto t0 = std::chrono::steady_clock::now();
    const bool mpc_due = stack_tick % mpc_every == 0;
    py::object out = fast.tick(state, fh, vx, vy, yaw_rate, have, feet_only, running, mpc_due,
                               horizon, since_plan, mpc_bad, tau_max);
    PyObject* s = state.ptr();
    bool stay = true;  // the next tick is the compiled one's too
    long failing = 0;  // the stack's failing ticks after this one (a compiled tick solved)
    if (PyBool_Check(out.ptr())) {
      // the fault detector judges this tick: the rest of LocomotionStack.step is the stack's
      // own (its compiled tick again where the detector found nothing), then what it changed
      out = get(st, nm.judged)(state, footholds, driven);
      stay = get(st, nm.compiled)().cast<bool>();
      stack_tick = get_long(st, nm.stack_tick);
      read_plan();
      have = get(dt_o, nm.have).cast<bool>();
      feet_only = get(dt_o, nm.feet_only).cast<bool>();
      running = get(dt_o, nm.running).cast<bool>();
      failing = get_long(st, nm.wbc_bad);
      first = true;  // the next compiled tick writes the stack's and detector's flags again
      g_clock.stack += seconds_since(t0);
    } else {
      if (mpc_due) {
        get(st, nm.solve_mpc)(*out);
        read_plan();
        out = fast.finish(horizon, since_plan, mpc_bad, tau_max);
      }
      if (out.is_none()) return py::make_tuple(i, 2);
      // LocomotionStack._after_fast
      if (first) {
        Py_INCREF(footholds.ptr());
        set(st, nm.footholds, footholds.ptr());
        set(st, nm.wbc_bad, PyLong_FromLong(0));
        Py_INCREF(Py_True);
        set(dt_o, nm.have, Py_True);
        first = false;
      }
      if (mpc_bad) {
        PyObject* c = PyObject_GetAttr(counters.ptr(), nm.fallback);
        if (c == nullptr) throw py::error_already_set();
        PyObject* one = PyLong_FromLong(1);
        PyObject* sum = PyNumber_Add(c, one);
        Py_DECREF(c);
        Py_XDECREF(one);
        set(counters.ptr(), nm.fallback, sum);
      }
      ++stack_tick;
      ++since_plan;
      set(st, nm.stack_tick, PyLong_FromLong(stack_tick));
      Py_INCREF(out.ptr());
      set(st, nm.last_tau, out.ptr());
      PyObject* nonfoot = PyObject_GetAttr(s, nm.nonfoot);
      if (nonfoot == nullptr) throw py::error_already_set();
      const int nf = PyObject_IsTrue(nonfoot);
      Py_DECREF(nonfoot);
      if (nf < 0) throw py::error_already_set();
      feet_only = nf == 0;
      have = true;
      PyObject* fo = feet_only ? Py_True : Py_False;
      Py_INCREF(fo);
      set(dt_o, nm.feet_only, fo);
      Py_INCREF(t_obj.ptr());
      set(dt_o, nm.det_t, t_obj.ptr());
      g_clock.stack += seconds_since(t0);
    }
    // the observers (Episode.on_step), before MuJoCo steps
    if (observe) on_step(state, command, plan, out);
    // World.step (its compiled path)
    t0 = std::chrono::steady_clock::now();
    const py::tuple res = ws.step(out.cast<DIn>(), track_load, false);
    const bool diverged = res[0].cast<bool>() || res[1].cast<bool>();
    if (diverged) {
      Py_INCREF(Py_True);
      set(w, nm.diverged, Py_True);
    }
    if (track_load && !res[2].is_none()) {
      const auto load = res[2].cast<std::array<double, 4>>();
      for (int k = 0; k < 4; ++k) impulse[k] = impulse[k] + dt * load[k];
      set(w, nm.impulse,
          py::make_tuple(impulse[0], impulse[1], impulse[2], impulse[3]).release().ptr());
    }
    g_clock.world += seconds_since(t0);
    // CommandCourse.advance(t, dt)
    if (walking_course && !(t < cs.start_time)) {
      PyObject* c = course.ptr();
      const double heading = cs.yaw + cs.dir;
      const double step = cs.speed * dt;
      cs.x += step * std::cos(heading);
      cs.y += step * std::sin(heading);
      cs.yaw += cs.yaw_rate * dt;
      cs.arc += step;
      cs.since += step;
      set_float(c, nm.x, cs.x);
      set_float(c, nm.y, cs.y);
      set_float(c, nm.yaw, cs.yaw);
      set_float(c, nm.arc, cs.arc);
      set_float(c, nm.since, cs.since);
      set_float(c, nm.expected, cs.arc);
      if (cs.since >= cs.spacing) {
        PyObject* r = PyObject_CallMethodNoArgs(c, nm.add_vertex);
        if (r == nullptr) throw py::error_already_set();
        Py_DECREF(r);
        cs.since = 0.0;
        set_float(c, nm.since, 0.0);
      }
    }
    // the new state, the tick count, Episode._check
    t0 = std::chrono::steady_clock::now();
    state = ws.state();
    g_clock.state += seconds_since(t0);
    ++g_clock.ticks;
    Py_INCREF(state.ptr());
    set(e, nm.state, state.ptr());
    ++tick;
    set(e, nm.tick, PyLong_FromLong(tick));
    const char* reason = "";
    if (diverged) {
      reason = "diverged";
    } else {
      const int flags = checks.check(state);
      if (flags & 1) {
        reason = "fall";
      } else if (failing >= solver_failure_ticks) {
        reason = "solver_failure";
      } else if (path_done) {
        reason = "path_done";
      } else if (off_course_on && (tick - 1) % course_every == 0 &&
                 get(e, nm.off_course)(state).cast<bool>()) {
        reason = "off_course";
      } else if (flags & 2) {
        reason = "field_edge";
      } else if (tick >= n_ticks) {
        reason = "time_limit";
      }
    }
    if (*reason) {
      set(e, nm.reason, PyUnicode_FromString(reason));
      return py::make_tuple(i + 1, 0);
    }
    if (!stay) return py::make_tuple(i + 1, 0);  // a fault found: the Python path's from now
  }
  return py::make_tuple(n, 0);
}

void bind_episode(py::module_& mod) {
  mod.def("run_ticks", &run_ticks,
          "Episode's ticks up to the next planner call in one call (episode.loop.Episode._stretch).");
  mod.def(
      "stretch_clock",
      [] { return py::make_tuple(g_clock.stack, g_clock.world, g_clock.state, g_clock.ticks); },
      "Seconds in the stretches' stack ticks, world steps and state readouts, and their ticks.");
}

}  // namespace native
