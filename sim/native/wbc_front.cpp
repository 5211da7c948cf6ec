// The whole-body QP's set-up in one compiled call: Pinocchio's terms, the foot Jacobians,
// the products and the elementwise assembly of controllers.wbc.WholeBodyController.compute,
// bit for bit what the Python path computes (sim/native/README.md says how).
//
// - Pinocchio: the same library functions the Python bindings call (the template
//   instantiations of libpinocchio_default), on the model and data objects of the Python
//   side (taken from their boost.python wrappers), so that everything the Python code reads
//   from `data` afterwards is there as before. The binding of computeAllTerms fills the lower
//   triangle of M from the upper one; so does this.
// - Products: numpy's own OpenBLAS (looked up in the process, by the path Python gives),
//   called with the arguments numpy's dot passes, so that the sums are numpy's.
// - Elementwise steps: the operations of controllers.wbc_kernel in the same order, compiled
//   without contraction into fused multiply-adds (-ffp-contract=off), as numba compiles them.

#include "wbc_front.hpp"

namespace native {

void bind_wbc_front(py::module_& mod) {
  py::class_<Front>(mod, "Front")
      .def(py::init<py::object, py::object, std::array<int, 4>, py::array, py::array,
                    py::array, py::array, py::array, py::array, py::array, py::array,
                    py::array, py::array, py::array, py::array, py::array, py::array,
                    py::array, py::array, py::array, py::array>())
      .def("terms", &Front::terms)
      .def("bind_daqp", &Front::bind_daqp)
      .def("solve", &Front::solve)
      .def("set_pattern_config", &Front::set_pattern_config)
      .def("reset_pattern", &Front::reset_pattern)
      .def("pattern", &Front::pattern)
      .def("tick", &Front::tick)
      .def("bind_detector", &Front::bind_detector)
      .def("record", &Front::record)
      .def("residual", &Front::residual)
      .def("assemble", &Front::assemble)
      .def("dot_nt", &Front::dot_nt)
      .def("dot_tn", &Front::dot_tn)
      .def("dot_mv", &Front::dot_mv);
}

}  // namespace native
