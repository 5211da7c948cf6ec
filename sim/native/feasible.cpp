// (being written)
#include "native.hpp"

namespace native {

void bind_feasible(py::module_& /*mod*/) {}

}  // namespace native
