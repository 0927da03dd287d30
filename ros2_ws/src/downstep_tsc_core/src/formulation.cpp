// The TSC QP's data from a state (placeholder until the formulation lands).
#include "bindings.h"

namespace downstep_tsc_core {

void register_formulation(pybind11::module_& m) { (void)m; }

}  // namespace downstep_tsc_core
