// (being written)
#include "native.hpp"

namespace native {

void bind_stability(py::module_& /*mod*/) {}

}  // namespace native
