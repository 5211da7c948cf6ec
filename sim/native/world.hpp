// sim.world.World's step and state readout in one compiled call each, on the MjModel / MjData
// of the Python side (by address), bit for bit the Python path (sim/native/README.md):
// the same MuJoCo functions in the same order, the same copies, numpy's own BLAS for the two
// rotations of the readout, libm for its angles (what Python's math module calls).
// world.cpp binds it; episode.cpp steps it tick after tick between two planner calls.
#pragma once
#include <chrono>
#include <cmath>
#include <cstdint>
#include <vector>

#include <mujoco/mujoco.h>

#include "native.hpp"

#include <structmember.h>  // after Python.h (native.hpp): T_OBJECT_EX

namespace native {

class WorldStep {
 public:
  WorldStep(std::uintptr_t model, std::uintptr_t data, py::object keep_model,
            py::object keep_data, std::vector<int> act, std::vector<int> foot_bodies,
            std::vector<int> foot_geoms, int base_body, int terrain_geom,
            std::vector<int> geom_leg, std::vector<bool> geom_trunk,
            std::vector<int> pin_from_qpos, std::vector<int> pin_from_qvel,
            std::vector<int> jq, std::vector<int> jv, std::vector<int> warnings,
            double max_speed, py::array foot_force)
      : m_(reinterpret_cast<mjModel*>(model)), d_(reinterpret_cast<mjData*>(data)),
        keep_model_(keep_model), keep_data_(keep_data), act_(act), foot_bodies_(foot_bodies),
        foot_geoms_(foot_geoms), base_(base_body), terrain_(terrain_geom), geom_leg_(geom_leg),
        geom_trunk_(geom_trunk), from_qpos_(pin_from_qpos), from_qvel_(pin_from_qvel),
        jq_(jq), jv_(jv), warnings_(warnings), max_speed_(max_speed), keep_force_(foot_force) {
    if (act_.size() != 12 || foot_bodies_.size() != 4 || foot_geoms_.size() != 4 ||
        jq_.size() != 12 || jv_.size() != 12) {
      throw std::invalid_argument("WorldStep: 12 joints and 4 feet expected");
    }
    if (static_cast<int>(geom_leg_.size()) != m_->ngeom ||
        static_cast<int>(geom_trunk_.size()) != m_->ngeom) {
      throw std::invalid_argument("WorldStep: one geom_leg / geom_trunk entry per geom");
    }
    for (int i : from_qpos_) check_index(i, m_->nq, "pin_from_qpos");
    for (int i : from_qvel_) check_index(i, m_->nv, "pin_from_qvel");
    for (int i : jq_) check_index(i, m_->nq, "jq");
    for (int i : jv_) check_index(i, m_->nv, "jv");
    for (int i : act_) check_index(i, m_->nu, "act");
    force_ = bound(foot_force, 12, "foot_force");
    gemv_ = blas().gemv;
  }

  // World.step without a friction patch: returns (bad_tau, diverged, load or None).
  py::tuple step(const DIn& tau_a, bool track_load, bool diverged) {
    const double* tau = in(tau_a, 12, "tau");
    bool bad_tau = false;
    for (int k = 0; k < 12; ++k) {
      if (!std::isfinite(tau[k])) bad_tau = true;
    }
    for (int k = 0; k < 12; ++k) {
      d_->ctrl[act_[k]] = bad_tau ? 0.0 : tau[k];
    }
    auto t0 = std::chrono::steady_clock::now();
    mj_step2(m_, d_);
    physics_s_ += seconds_since(t0);
    read_forces();
    py::object load = py::none();
    if (track_load) {
      load = terrain_load();
    }
    t0 = std::chrono::steady_clock::now();
    mj_step1(m_, d_);
    physics_s_ += seconds_since(t0);
    bool div = false;
    if (!(diverged || bad_tau)) {
      div = diverged_now();
    }
    return py::make_tuple(bad_tau, div, load);
  }

  // World._read_forces.
  void read_forces() {
    if (d_->ncon == 0) {
      for (int k = 0; k < 12; ++k) force_[k] = 0.0;
      return;
    }
    mj_rnePostConstraint(m_, d_);
    for (int i = 0; i < 4; ++i) {
      for (int j = 0; j < 3; ++j) {
        force_[3 * i + j] = d_->cfrc_ext[6 * foot_bodies_[i] + 3 + j];
      }
    }
  }

  // World.state: the RobotState of now (its fields set as its dataclass __init__ sets them,
  // without the call: sim.state.RobotState is a frozen dataclass with __slots__ and no
  // __post_init__, whose slots are written here through their member offsets).
  py::object state() {
    if (state_type_ == nullptr) bind_state_type();
    const py::tuple fields = state_fields();
    PyObject* obj = state_type_->tp_alloc(state_type_, 0);
    if (obj == nullptr) throw py::error_already_set();
    for (size_t k = 0; k < slot_offsets_.size(); ++k) {
      PyObject* v = PyTuple_GET_ITEM(fields.ptr(), k);
      Py_INCREF(v);
      *reinterpret_cast<PyObject**>(reinterpret_cast<char*>(obj) + slot_offsets_[k]) = v;
    }
    return py::reinterpret_steal<py::object>(obj);
  }

  // World.state's fields, in RobotState's order.
  py::tuple state_fields() {
    const mjData* d = d_;
    auto R = py::array_t<double>({3, 3});
    double* r = R.mutable_data();
    for (int k = 0; k < 9; ++k) r[k] = d->xmat[9 * base_ + k];
    bool contact[4] = {false, false, false, false};
    bool nonfoot = false, trunk = false;
    for (int i = 0; i < d->ncon; ++i) {
      const int g0 = d->contact[i].geom[0], g1 = d->contact[i].geom[1];
      const int other = g0 == terrain_ ? g1 : g0;
      const int leg = geom_leg_[other];
      if (leg >= 0) {
        contact[leg] = true;
      } else {
        nonfoot = true;
      }
      if (geom_trunk_[other]) trunk = true;
    }
    const int nq = static_cast<int>(from_qpos_.size()), nv = static_cast<int>(from_qvel_.size());
    auto q_pin = py::array_t<double>(nq);
    auto v_pin = py::array_t<double>(nv);
    double* qp = q_pin.mutable_data();
    double* vp = v_pin.mutable_data();
    for (int k = 0; k < nq; ++k) qp[k] = d->qpos[from_qpos_[k]];
    for (int k = 0; k < nv; ++k) vp[k] = d->qvel[from_qvel_[k]];
    alignas(64) double vb[3];
    gemv_(kRowMajor, kTrans, 3, 3, 1.0, r, 3, d->qvel, 1, 0.0, vb, 1);  // R.T.dot(qvel[0:3])
    for (int k = 0; k < 3; ++k) vp[k] = vb[k];
    auto omega = py::array_t<double>(3);
    gemv_(kRowMajor, kNoTrans, 3, 3, 1.0, r, 3, d->qvel + 3, 1, 0.0, omega.mutable_data(), 1);
    // sim.state.rot_to_rpy
    const double pitch = -std::asin(std::fmin(1.0, std::fmax(-1.0, r[6])));
    const double roll = std::atan2(r[7], r[8]);
    const double yaw = std::atan2(r[3], r[0]);
    auto rpy = vec({roll, pitch, yaw});
    auto q = py::array_t<double>(12), dq = py::array_t<double>(12);
    for (int k = 0; k < 12; ++k) {
      q.mutable_data()[k] = d->qpos[jq_[k]];
      dq.mutable_data()[k] = d->qvel[jv_[k]];
    }
    auto feet = py::array_t<double>({4, 3});
    for (int i = 0; i < 4; ++i) {
      for (int j = 0; j < 3; ++j) feet.mutable_data()[3 * i + j] = d->geom_xpos[3 * foot_geoms_[i] + j];
    }
    auto flags = py::array_t<bool>(4);
    for (int i = 0; i < 4; ++i) flags.mutable_data()[i] = contact[i];
    auto force = py::array_t<double>({4, 3});
    for (int k = 0; k < 12; ++k) force.mutable_data()[k] = force_[k];
    const double* com = d->subtree_com + 3 * base_;
    return py::make_tuple(
        d->time, vec({d->qpos[0], d->qpos[1], d->qpos[2]}),
        vec({d->qpos[3], d->qpos[4], d->qpos[5], d->qpos[6]}), R, rpy,
        vec({d->qvel[0], d->qvel[1], d->qvel[2]}), omega, q, dq, q_pin, v_pin, feet, flags,
        force, vec({com[0], com[1], com[2]}), nonfoot, trunk);
  }

 double physics_s() const { return physics_s_; }

 private:
  // RobotState's slots in its fields' order (each a member descriptor of an object slot).
  void bind_state_type() {
    const py::object cls = py::module_::import("sim.state").attr("RobotState");
    const py::object names = cls.attr("__dataclass_fields__");
    if (py::hasattr(cls, "__post_init__") || py::len(names) != 17) {
      throw std::runtime_error("sim.state.RobotState: 17 fields and no __post_init__ expected");
    }
    std::vector<Py_ssize_t> offsets;
    for (const py::handle name : names) {
      const py::object descr = cls.attr("__dict__")[name];
      if (!Py_IS_TYPE(descr.ptr(), &PyMemberDescr_Type)) {
        throw std::runtime_error("sim.state.RobotState: a slotted dataclass expected");
      }
      const PyMemberDef* member = reinterpret_cast<PyMemberDescrObject*>(descr.ptr())->d_member;
      if (member->type != T_OBJECT_EX) {
        throw std::runtime_error("sim.state.RobotState: object slots expected");
      }
      offsets.push_back(member->offset);
    }
    keep_state_type_ = cls;
    state_type_ = reinterpret_cast<PyTypeObject*>(cls.ptr());
    slot_offsets_ = std::move(offsets);
  }

  static void check_index(int i, int n, const char* name) {
    if (i < 0 || i >= n) throw std::invalid_argument(std::string(name) + ": index out of range");
  }

  static py::array_t<double> vec(std::initializer_list<double> values) {
    py::array_t<double> out(static_cast<py::ssize_t>(values.size()));
    double* p = out.mutable_data();
    for (double x : values) *p++ = x;
    return out;
  }

  // sim.world._diverged
  bool diverged_now() const {
    for (int w : warnings_) {
      if (d_->warning[w].number != 0) return true;
    }
    for (int k = 0; k < m_->nq; ++k) {
      if (!std::isfinite(d_->qpos[k])) return true;
    }
    double mx = 0.0;
    for (int k = 0; k < m_->nv; ++k) {
      const double a = std::fabs(d_->qvel[k]);
      if (a != a) return false;
      if (a > mx) mx = a;
    }
    return mx > max_speed_;
  }

  // sim.terrain_load._load, between mj_step2 and mj_step1.
  py::tuple terrain_load() const {
    const mjData* d = d_;
    const bool pyramidal = m_->opt.cone == mjCONE_PYRAMIDAL;
    double fz = 0.0, sx = 0.0, sy = 0.0, sz = 0.0;
    for (int i = 0; i < d->ncon; ++i) {
      const mjContact& con = d->contact[i];
      const int g0 = con.geom[0], g1 = con.geom[1];
      if ((g0 == terrain_) == (g1 == terrain_)) continue;
      const int adr = con.efc_address;
      double a = 0.0, b = 0.0, c = 0.0;
      if (adr >= 0) {
        const int k = con.dim;
        const mjtNum* f = d->efc_force + adr;
        if (!pyramidal) {
          a = f[0];
          if (k > 1) {
            b = f[1];
            c = f[2];
          }
        } else if (k == 1) {
          a = f[0];
        } else {
          for (int e = 0; e < 2 * (k - 1); ++e) a += f[e];
          b = (f[0] - f[1]) * con.friction[0];
          c = (f[2] - f[3]) * con.friction[1];
        }
      }
      const mjtNum* fr = con.frame;
      double z = fr[2] * a + fr[5] * b + fr[8] * c;
      if (g0 != terrain_) z = -z;
      if (z <= 0.0) continue;
      fz += z;
      sx += z * con.pos[0];
      sy += z * con.pos[1];
      sz += z * con.pos[2];
    }
    return py::make_tuple(fz, sx, sy, sz);
  }

  mjModel* m_;
  mjData* d_;
  py::object keep_model_, keep_data_;
  std::vector<int> act_, foot_bodies_, foot_geoms_;
  int base_, terrain_;
  std::vector<int> geom_leg_;
  std::vector<bool> geom_trunk_;
  std::vector<int> from_qpos_, from_qvel_, jq_, jv_, warnings_;
  double max_speed_;
  py::array keep_force_;
  double* force_ = nullptr;
  gemv_t gemv_ = nullptr;
  double physics_s_ = 0.0;  // wall time in mj_step2 + mj_step1 (bench.perf's breakdown)
  py::object keep_state_type_;
  PyTypeObject* state_type_ = nullptr;
  std::vector<Py_ssize_t> slot_offsets_;
};


}  // namespace native
