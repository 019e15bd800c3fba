# Portable Linux builds of the Python module: the `ziglang` package's clang, targeting an old glibc
# (2.28 by default: manylinux_2_28, the floor of Blender's own Linux builds) and linking LLVM's
# libc++ and compiler-rt statically, so the module needs no libstdc++ or libgcc_s at all.
#
#   cmake -DCMAKE_TOOLCHAIN_FILE=cmake/zig-toolchain.cmake [-DHANDSCULPT_GLIBC=2.28] ...
#
# pyproject.toml selects it for every wheel; the C++ tests (ctest) keep the system compiler, since
# the system's GoogleTest is built against libstdc++.
# The host's own architecture (no CMAKE_SYSTEM_NAME: this is not a cross build, so CMake and
# FindPython keep treating the target as the machine they run on).
if(NOT DEFINED HANDSCULPT_GLIBC)
  set(HANDSCULPT_GLIBC 2.28)
endif()
set(HANDSCULPT_GLIBC "${HANDSCULPT_GLIBC}" CACHE STRING "glibc version the module targets")
# try_compile projects read this file again: hand them the settings.
list(APPEND CMAKE_TRY_COMPILE_PLATFORM_VARIABLES HANDSCULPT_GLIBC HANDSCULPT_ZIG)

if(NOT HANDSCULPT_ZIG)
  # The zig binary of the ziglang package, found through the Python that runs the build.
  set(_hs_python "")
  foreach(_candidate IN ITEMS "${Python_EXECUTABLE}" "${Python3_EXECUTABLE}" "$ENV{HANDSCULPT_PYTHON}")
    if(_candidate AND _hs_python STREQUAL "")
      set(_hs_python "${_candidate}")
    endif()
  endforeach()
  if(_hs_python STREQUAL "")
    find_program(_hs_python NAMES python3 python REQUIRED)
  endif()
  execute_process(
    COMMAND "${_hs_python}" -c "import os, ziglang; print(os.path.join(os.path.dirname(ziglang.__file__), 'zig'))"
    OUTPUT_VARIABLE _hs_zig OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _hs_rc ERROR_QUIET)
  if(NOT _hs_rc EQUAL 0 OR NOT EXISTS "${_hs_zig}")
    message(FATAL_ERROR "zig-toolchain: ${_hs_python} has no `ziglang` package "
                        "(pip install ziglang, or set HANDSCULPT_ZIG to a zig binary)")
  endif()
  set(HANDSCULPT_ZIG "${_hs_zig}" CACHE FILEPATH "zig binary (from the ziglang package)")
endif()

# Wrappers: CMake wants one executable per tool.
set(_hs_bin "${CMAKE_BINARY_DIR}/zig-${HANDSCULPT_GLIBC}")
set(_hs_target "${CMAKE_HOST_SYSTEM_PROCESSOR}-linux-gnu.${HANDSCULPT_GLIBC}")
foreach(_tool IN ITEMS cc c++ ar ranlib)
  if(_tool MATCHES "^(cc|c\\+\\+)$")
    set(_hs_args "${_tool} -target ${_hs_target}")
  else()
    set(_hs_args "${_tool}")
  endif()
  file(WRITE "${_hs_bin}/${_tool}" "#!/bin/sh\nexec \"${HANDSCULPT_ZIG}\" ${_hs_args} \"$@\"\n")
  file(CHMOD "${_hs_bin}/${_tool}" PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE
       GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
endforeach()
set(CMAKE_C_COMPILER "${_hs_bin}/cc")
set(CMAKE_CXX_COMPILER "${_hs_bin}/c++")
set(CMAKE_AR "${_hs_bin}/ar" CACHE FILEPATH "" FORCE)
set(CMAKE_RANLIB "${_hs_bin}/ranlib" CACHE FILEPATH "" FORCE)
