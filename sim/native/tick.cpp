// sim.native's NominalTick (tick.hpp): its Python binding.
#include "tick.hpp"

namespace native {

void bind_tick(py::module_& mod) {
  py::class_<NominalTick>(mod, "NominalTick")
      .def(py::init<py::object, py::object, py::object, py::list, py::array, py::array,
                    py::array>())
      .def("tick", &NominalTick::tick)
      .def("finish", &NominalTick::finish)
      .def("timing", &NominalTick::timing)
      .def_property_readonly("clock", &NominalTick::clock);
}

}  // namespace native
