// Registration functions of the module's parts (one per source file that binds).
#pragma once

#include <pybind11/pybind11.h>

namespace downstep_tsc_core {

void register_formulation(pybind11::module_& m);  // formulation.cpp: dynamics, outputs, QP data
void register_qp(pybind11::module_& m);           // qp.cpp: OSQP's embedded solver

}  // namespace downstep_tsc_core
