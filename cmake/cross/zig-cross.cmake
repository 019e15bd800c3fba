# Cross builds of the Python module for Windows and macOS with the `ziglang` package's clang, from
# Linux (scripts/cross_wheels.py drives it; docs/platforms.md says what is checked).
#
#   cmake -DCMAKE_TOOLCHAIN_FILE=cmake/cross/zig-cross.cmake -DHANDSCULPT_TARGET=<target> \
#         -DHANDSCULPT_ZIG=<zig> -DPython_INCLUDE_DIR=<headers> [-DPython_LIBRARY=<import lib>] ...
#
# <target> is one of
#   x86_64-windows-gnu      Windows x64: mingw-w64 and UCRT, the C++ runtime (libc++, libunwind)
#                           linked statically, Python's API from python3X.dll's import library;
#   aarch64-macos.11.0      Apple Silicon, macOS 11.0 and later;
#   x86_64-macos.10.15      Intel Macs, macOS 10.15 and later;
# zig links its libc++ statically on every target, so the module needs only the system's own
# libraries (UCRT and KERNEL32 on Windows, libSystem on macOS).
if(NOT HANDSCULPT_TARGET OR NOT HANDSCULPT_ZIG)
  message(FATAL_ERROR "zig-cross: set HANDSCULPT_TARGET and HANDSCULPT_ZIG")
endif()
list(APPEND CMAKE_TRY_COMPILE_PLATFORM_VARIABLES HANDSCULPT_TARGET HANDSCULPT_ZIG)

if(HANDSCULPT_TARGET MATCHES "^x86_64-windows-gnu$")
  set(CMAKE_SYSTEM_NAME Windows)
  set(CMAKE_SYSTEM_PROCESSOR AMD64)
elseif(HANDSCULPT_TARGET MATCHES "^(aarch64|x86_64)-macos(\\.[0-9.]+)?$")
  set(CMAKE_SYSTEM_NAME Darwin)
  if(CMAKE_MATCH_1 STREQUAL "aarch64")
    set(CMAKE_SYSTEM_PROCESSOR arm64)
  else()
    set(CMAKE_SYSTEM_PROCESSOR x86_64)
  endif()
  # The deployment target is in the zig target; no SDK is needed (zig carries libSystem's stubs).
  set(CMAKE_OSX_SYSROOT "" CACHE PATH "" FORCE)
  set(CMAKE_OSX_DEPLOYMENT_TARGET "" CACHE STRING "" FORCE)
  set(CMAKE_OSX_ARCHITECTURES "" CACHE STRING "" FORCE)
else()
  message(FATAL_ERROR "zig-cross: unknown HANDSCULPT_TARGET '${HANDSCULPT_TARGET}'")
endif()

# Wrappers: CMake wants one executable per tool.
set(_hs_bin "${CMAKE_BINARY_DIR}/zig-${HANDSCULPT_TARGET}")
foreach(_tool IN ITEMS cc c++ ar ranlib rc)
  if(_tool MATCHES "^(cc|c\\+\\+)$")
    set(_hs_args "${_tool} -target ${HANDSCULPT_TARGET}")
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
set(CMAKE_RC_COMPILER "${_hs_bin}/rc" CACHE FILEPATH "" FORCE)

# Only the given headers and libraries: nothing of this Linux machine's own.
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE BOTH)
set(HANDSCULPT_CROSS ON)
