cmake_minimum_required(VERSION 3.16)
project(downstep_tsc_core LANGUAGES C CXX)

# The TSC's compiled core: one pybind11 module (downstep_tsc_core._core) over MuJoCo's C API.
# Everything comes from the venv's wheels: pybind11 (its CMake config), mujoco (its headers and
# libmujoco.so.<version>, shared with `import mujoco` through the rpath).
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)

execute_process(
  COMMAND ${Python3_EXECUTABLE} -m pybind11 --cmakedir
  OUTPUT_VARIABLE pybind11_DIR OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
find_package(pybind11 CONFIG REQUIRED)

# mujoco wheel: package folder, version (the library's file name carries it)
execute_process(
  COMMAND ${Python3_EXECUTABLE} -c
    "import mujoco, os; print(os.path.dirname(mujoco.__file__) + ';' + mujoco.__version__)"
  OUTPUT_VARIABLE _mj OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
list(GET _mj 0 MUJOCO_DIR)
list(GET _mj 1 MUJOCO_VERSION)
set(MUJOCO_LIB "${MUJOCO_DIR}/libmujoco.so.${MUJOCO_VERSION}")
if(NOT EXISTS "${MUJOCO_LIB}")
  message(FATAL_ERROR "the mujoco wheel has no ${MUJOCO_LIB}")
endif()
message(STATUS "downstep_tsc_core: MuJoCo ${MUJOCO_VERSION} from ${MUJOCO_DIR}")

file(GLOB CORE_SOURCES CONFIGURE_DEPENDS src/*.cpp)
pybind11_add_module(_core MODULE ${CORE_SOURCES})
target_include_directories(_core PRIVATE src "${MUJOCO_DIR}/include")
target_link_libraries(_core PRIVATE "${MUJOCO_LIB}")
set_target_properties(_core PROPERTIES BUILD_RPATH "${MUJOCO_DIR}" INSTALL_RPATH "${MUJOCO_DIR}")
target_compile_definitions(_core PRIVATE DOWNSTEP_MUJOCO_VERSION="${MUJOCO_VERSION}")
target_compile_options(_core PRIVATE -O3 -Wall -Wextra)  # -O3: the formulation 20 % faster than -O2
include(cmake/osqp_embedded.cmake)  # OSQP's embedded solver (src/qp.cpp)

ament_python_install_package(${PROJECT_NAME})
install(TARGETS _core LIBRARY DESTINATION "${PYTHON_INSTALL_DIR}/${PROJECT_NAME}")

ament_package()
