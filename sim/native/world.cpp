// sim.native's WorldStep (world.hpp): its Python binding.
#include "world.hpp"

namespace native {

void bind_world(py::module_& mod) {
  py::class_<WorldStep>(mod, "WorldStep")
      .def(py::init<std::uintptr_t, std::uintptr_t, py::object, py::object, std::vector<int>,
                    std::vector<int>, std::vector<int>, int, int, std::vector<int>,
                    std::vector<bool>, std::vector<int>, std::vector<int>, std::vector<int>,
                    std::vector<int>, std::vector<int>, double, py::array>())
      .def("step", &WorldStep::step)
      .def("state", &WorldStep::state)
      .def("state_fields", &WorldStep::state_fields)
      .def_property_readonly("physics_s", &WorldStep::physics_s);
}

}  // namespace native
