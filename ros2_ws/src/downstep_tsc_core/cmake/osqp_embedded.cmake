# OSQP's embedded solver of the dense TSC QP (src/qp.cpp), linked into _core.
#
# At build time tools/generate_osqp.py sets up the two dense problems (n = 10, m = 19 and 28)
# exactly as downstep_controller.qp_solver.DenseQPSolver does, with ControllerParams' defaults,
# and writes OSQP's embedded (mode 2) workspaces, prefixed tsc1_ and tsc2_, into the build
# folder. OSQP's C sources come from the same osqp wheel (osqp/codegen/codegen_src) and are
# compiled once for both workspaces; every OSQP symbol is hidden inside the module (the wheel's
# own osqp extension, loaded in the same process, has the same function names).

execute_process(
  COMMAND ${Python3_EXECUTABLE} -c
    "import osqp, os; print(os.path.join(os.path.dirname(osqp.__file__), 'codegen', 'codegen_src') + ';' + osqp.__version__)"
  OUTPUT_VARIABLE _osqp OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
list(GET _osqp 0 OSQP_CODEGEN_SRC)
list(GET _osqp 1 OSQP_VERSION)
if(NOT EXISTS "${OSQP_CODEGEN_SRC}/src/osqp_api.c")
  message(FATAL_ERROR "the osqp wheel ships no codegen sources in ${OSQP_CODEGEN_SRC}")
endif()
message(STATUS "downstep_tsc_core: OSQP ${OSQP_VERSION} embedded sources from ${OSQP_CODEGEN_SRC}")

set(OSQP_GEN_DIR "${CMAKE_CURRENT_BINARY_DIR}/osqp_generated")
set(OSQP_CONTROLLER_PKG "${CMAKE_CURRENT_SOURCE_DIR}/../downstep_controller/downstep_controller")
set(OSQP_GEN_OUTPUTS "${OSQP_GEN_DIR}/osqp_configure.h" "${OSQP_GEN_DIR}/osqp_workspaces.c")
foreach(_k 1 2)
  list(APPEND OSQP_GEN_OUTPUTS "${OSQP_GEN_DIR}/tsc${_k}_workspace.c"
    "${OSQP_GEN_DIR}/tsc${_k}_workspace.h" "${OSQP_GEN_DIR}/tsc${_k}_state.c")
endforeach()
add_custom_command(
  OUTPUT ${OSQP_GEN_OUTPUTS}
  COMMAND ${Python3_EXECUTABLE} "${CMAKE_CURRENT_SOURCE_DIR}/tools/generate_osqp.py"
    --out "${OSQP_GEN_DIR}" --controller-pkg "${OSQP_CONTROLLER_PKG}" --n 10 --rows-per-foot 9
    --feet 1 2
  DEPENDS tools/generate_osqp.py "${OSQP_CONTROLLER_PKG}/params.py"
    "${OSQP_CONTROLLER_PKG}/qp_solver.py"
  COMMENT "Generating OSQP's embedded workspaces of the TSC QP"
  VERBATIM)

file(GLOB OSQP_C_SOURCES "${OSQP_CODEGEN_SRC}/src/*.c")
# The workspaces are compiled through their tsc<k>_state.c (which includes them).
add_library(tsc_osqp STATIC ${OSQP_C_SOURCES} ${OSQP_GEN_OUTPUTS})
set_source_files_properties("${OSQP_GEN_DIR}/tsc1_workspace.c" "${OSQP_GEN_DIR}/tsc2_workspace.c"
  PROPERTIES HEADER_FILE_ONLY ON)
target_include_directories(tsc_osqp
  PUBLIC "${OSQP_CODEGEN_SRC}/inc/public" "${OSQP_GEN_DIR}" src
  PRIVATE "${OSQP_CODEGEN_SRC}/inc/private")
set_target_properties(tsc_osqp PROPERTIES POSITION_INDEPENDENT_CODE ON C_VISIBILITY_PRESET hidden)
target_compile_options(tsc_osqp PRIVATE -O3)

target_link_libraries(_core PRIVATE tsc_osqp)
target_compile_definitions(_core PRIVATE DOWNSTEP_OSQP_VERSION="${OSQP_VERSION}")
