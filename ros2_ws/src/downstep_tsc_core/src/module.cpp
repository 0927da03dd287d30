// downstep_tsc_core._core: the module definition. Each part registers its own bindings.
#include <pybind11/pybind11.h>

#include <mujoco/mujoco.h>

#include "bindings.h"

namespace py = pybind11;

PYBIND11_MODULE(_core, m) {
  m.doc() = "The TSC tick's hot path in C++ over MuJoCo's C API (downstep_tsc_core).";
  // The MuJoCo this module was compiled and linked against; the Python side refuses to run
  // when it differs from the imported mujoco (downstep_tsc_core.load).
  m.attr("MUJOCO_VERSION_BUILT") = DOWNSTEP_MUJOCO_VERSION;
  m.def("mujoco_version_linked", []() { return std::string(mj_versionString()); },
        "mj_versionString() of the libmujoco this module is linked to.");
  downstep_tsc_core::register_formulation(m);
  downstep_tsc_core::register_qp(m);
}
