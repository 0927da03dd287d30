// OSQP's embedded solver for the dense TSC QP (placeholder until it lands).
#include "bindings.h"

namespace downstep_tsc_core {

void register_qp(pybind11::module_& m) { (void)m; }

}  // namespace downstep_tsc_core
