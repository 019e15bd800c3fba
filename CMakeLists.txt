cmake_minimum_required(VERSION 3.20)
project(handsculpt VERSION 0.1.0 LANGUAGES CXX)

# The core is a plain C++ library; the Python module and the C++ tests are optional layers on top.
if(DEFINED SKBUILD)
  set(_handsculpt_python_default ON)
else()
  set(_handsculpt_python_default OFF)
endif()
option(HANDSCULPT_PYTHON "Build the pybind11 module handsculpt._core" ${_handsculpt_python_default})
option(HANDSCULPT_TESTS "Build the GoogleTest suite (run by ctest)" OFF)
option(HANDSCULPT_FUZZ "Build the C++ fuzz targets of cpp/fuzz (sanitized; see scripts/fuzz)" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

include(cmake/glm.cmake)  # the installed GLM, else a pinned release fetched
find_package(Threads REQUIRED)

add_library(handsculpt_core STATIC
  cpp/src/bspline.cpp
  cpp/src/grid.cpp
  cpp/src/surface.cpp
  cpp/src/projection.cpp
  cpp/src/locator.cpp
  cpp/src/exact_hit.cpp
  cpp/src/binding.cpp
  cpp/src/deform.cpp
  cpp/src/blend.cpp
  cpp/src/parallel.cpp
  cpp/src/earlier.cpp
  cpp/src/kernels/dispatch.cpp
)
add_library(handsculpt::core ALIAS handsculpt_core)
target_include_directories(handsculpt_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/cpp/include>)
target_link_libraries(handsculpt_core PUBLIC glm::glm Threads::Threads)
# Portable baseline (any x86-64); the hot kernels are compiled once more per wider instruction set
# and chosen at run time (cpp/src/kernels). -fno-math-errno lets sqrt vectorise (errno is never
# read).
if(MSVC)
  set(_handsculpt_flags /O2 /W4)
else()
  set(_handsculpt_flags -O3 -fno-math-errno -Wall -Wextra -Wpedantic)
endif()
target_compile_options(handsculpt_core PRIVATE ${_handsculpt_flags})
# The target's architecture: CMAKE_OSX_ARCHITECTURES where set (macOS builds one per wheel; a
# universal2 build gets the baseline only), else the processor CMake reports.
if(CMAKE_OSX_ARCHITECTURES)
  set(_handsculpt_arch "${CMAKE_OSX_ARCHITECTURES}")
else()
  set(_handsculpt_arch "${CMAKE_SYSTEM_PROCESSOR}")
endif()
if(_handsculpt_arch MATCHES "^(x86_64|AMD64|amd64)$")
  set(_handsculpt_isas v4 v3 baseline)
  # dispatch.cpp offers the wide kernels only when they are built.
  target_compile_definitions(handsculpt_core PRIVATE HANDSCULPT_WIDE_KERNELS=1)
else()
  set(_handsculpt_isas baseline)
endif()
foreach(isa IN LISTS _handsculpt_isas)
  add_library(handsculpt_kernels_${isa} OBJECT cpp/src/kernels/kernels.cpp)
  target_compile_definitions(handsculpt_kernels_${isa} PRIVATE HS_KERNEL_NS=${isa})
  target_compile_options(handsculpt_kernels_${isa} PRIVATE ${_handsculpt_flags})
  if(NOT isa STREQUAL "baseline")
    if(MSVC)  # not built here (docs/platforms.md): the nearest /arch levels
      if(isa STREQUAL "v4")
        target_compile_options(handsculpt_kernels_${isa} PRIVATE /arch:AVX512)
      else()
        target_compile_options(handsculpt_kernels_${isa} PRIVATE /arch:AVX2)
      endif()
    elseif(HANDSCULPT_ZIG)  # zig's clang spells the CPU models with underscores
      target_compile_options(handsculpt_kernels_${isa} PRIVATE -march=x86_64_${isa})
    else()
      target_compile_options(handsculpt_kernels_${isa} PRIVATE -march=x86-64-${isa})
    endif()
  endif()
  target_sources(handsculpt_core PRIVATE $<TARGET_OBJECTS:handsculpt_kernels_${isa}>)
endforeach()

if(HANDSCULPT_PYTHON)
  if(HANDSCULPT_CROSS)
    # A cross build (cmake/cross/zig-cross.cmake): the target's headers and, on Windows, its
    # import library are given as Python_INCLUDE_DIR / Python_LIBRARY; no interpreter runs.
    find_package(Python 3.11 REQUIRED COMPONENTS Development.Module)
  else()
    find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
  endif()
  find_package(pybind11 CONFIG REQUIRED)
  if(HANDSCULPT_CROSS AND APPLE)
    # zig 0.15.2's Mach-O linker crashes on -bundle: the module is a dylib (MH_DYLIB), which
    # CPython loads the same way (dlopen); scripts/check_wheels.py reads what it became.
    set(CMAKE_SHARED_MODULE_CREATE_CXX_FLAGS "-shared -Wl,-headerpad_max_install_names")
  endif()
  python_add_library(_core MODULE
    cpp/bindings/module.cpp
    cpp/bindings/bind_surface.cpp
    cpp/bindings/bind_binding.cpp
    cpp/bindings/bind_earlier.cpp
    cpp/bindings/bind_blend.cpp
    WITH_SOABI)
  target_link_libraries(_core PRIVATE handsculpt::core pybind11::headers)
  install(TARGETS _core DESTINATION handsculpt)
endif()

if(HANDSCULPT_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_executable(handsculpt_tests
    tests/cpp/bspline_test.cpp
    tests/cpp/locator_test.cpp
    tests/cpp/surface_test.cpp
    tests/cpp/deform_test.cpp
    tests/cpp/earlier_test.cpp
    tests/cpp/exact_hit_test.cpp
    tests/cpp/blend_test.cpp
    tests/cpp/validation_cost_test.cpp)
  target_link_libraries(handsculpt_tests PRIVATE handsculpt::core GTest::gtest_main)
  include(GoogleTest)
  gtest_discover_tests(handsculpt_tests)
endif()

if(HANDSCULPT_FUZZ)
  add_subdirectory(cpp/fuzz)
endif()
