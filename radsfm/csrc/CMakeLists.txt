# Build of the radsfm C++ core (scikit-build-core: cmake.source-dir = "radsfm/csrc").
#   radsfm_core     static library: everything under this directory except bindings/ and testing/
#   radsfm._core    the runtime extension module (bindings/)
#   radsfm._testing test- and benchmark-only bindings (testing/), linking the same core
cmake_minimum_required(VERSION 3.18)
project(radsfm LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

# One version: the [project] version of pyproject.toml, passed by scikit-build-core.
if(DEFINED SKBUILD_PROJECT_VERSION)
  set(RADSFM_VERSION "${SKBUILD_PROJECT_VERSION}")
else()
  set(RADSFM_VERSION "0.0.0")
endif()

find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)

# Eigen from the cmeel-eigen wheel (ships Eigen3Config.cmake), so no system package is needed.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c "import cmeel, os; print(os.path.join(cmeel.__path__[0], '..', 'cmeel.prefix'))"
  OUTPUT_VARIABLE CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(CMEEL_PREFIX)
  list(APPEND CMAKE_PREFIX_PATH "${CMEEL_PREFIX}")
endif()
find_package(Eigen3 3.4 CONFIG REQUIRED)

execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE)
find_package(nanobind CONFIG REQUIRED)

find_package(Threads REQUIRED)

set(CSRC ${CMAKE_CURRENT_SOURCE_DIR})
file(GLOB_RECURSE RADSFM_CORE_SOURCES CONFIGURE_DEPENDS ${CSRC}/*.cc)
list(FILTER RADSFM_CORE_SOURCES EXCLUDE REGEX "^${CSRC}/(bindings|testing)/.*")

add_library(radsfm_core STATIC ${RADSFM_CORE_SOURCES})
target_include_directories(radsfm_core PUBLIC ${CSRC})
target_link_libraries(radsfm_core PUBLIC Eigen3::Eigen Threads::Threads)
target_compile_options(radsfm_core PRIVATE -O3 -Wall -Wextra -Wno-unused-parameter)

file(GLOB RADSFM_BINDING_SOURCES CONFIGURE_DEPENDS ${CSRC}/bindings/*.cc)
nanobind_add_module(_core NB_STATIC ${RADSFM_BINDING_SOURCES})
target_link_libraries(_core PRIVATE radsfm_core)
target_compile_options(_core PRIVATE -O3)
target_compile_definitions(_core PRIVATE RADSFM_VERSION="${RADSFM_VERSION}")

file(GLOB RADSFM_TESTING_SOURCES CONFIGURE_DEPENDS ${CSRC}/testing/*.cc)
nanobind_add_module(_testing NB_STATIC ${RADSFM_TESTING_SOURCES})
target_link_libraries(_testing PRIVATE radsfm_core)
target_compile_options(_testing PRIVATE -O3)

install(TARGETS _core _testing LIBRARY DESTINATION radsfm)
