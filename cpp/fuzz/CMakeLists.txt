# The C++ fuzz targets (HANDSCULPT_FUZZ=ON): with clang, libFuzzer binaries (-fsanitize=fuzzer);
# with any other compiler, the same targets linked with driver.cpp (corpus replay plus seeded
# mutations). Both build the whole core with AddressSanitizer and UndefinedBehaviorSanitizer
# unless HANDSCULPT_FUZZ_SANITIZE is OFF. scripts/fuzz builds and runs them.
if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  set(_fuzz_default_engine libfuzzer)
else()
  set(_fuzz_default_engine driver)
endif()
set(HANDSCULPT_FUZZ_ENGINE "${_fuzz_default_engine}" CACHE STRING
    "libfuzzer (clang's -fsanitize=fuzzer) or driver (cpp/fuzz/driver.cpp, any compiler)")
set_property(CACHE HANDSCULPT_FUZZ_ENGINE PROPERTY STRINGS libfuzzer driver)
option(HANDSCULPT_FUZZ_SANITIZE "Build the core and the fuzz targets with ASan and UBSan" ON)

# -O1: quicker to build (CI builds this from scratch) and clearer stacks; still fast to run.
set(_fuzz_flags -O1 -g -fno-omit-frame-pointer)
if(HANDSCULPT_FUZZ_SANITIZE)
  # float-cast-overflow is not part of "undefined" in GCC: a NaN or huge double cast to an index is
  # exactly what hostile input does. Every report stops the run.
  list(APPEND _fuzz_flags -fsanitize=address,undefined,float-cast-overflow
       -fno-sanitize-recover=all)
endif()
set(_fuzz_core_flags ${_fuzz_flags})
if(HANDSCULPT_FUZZ_ENGINE STREQUAL "libfuzzer")
  list(APPEND _fuzz_core_flags -fsanitize=fuzzer-no-link)  # coverage for libFuzzer's guidance
endif()
# The core is instrumented too: that is where the bugs would be.
foreach(_target IN ITEMS handsculpt_core handsculpt_kernels_v4 handsculpt_kernels_v3
                        handsculpt_kernels_baseline)
  if(TARGET ${_target})
    target_compile_options(${_target} PRIVATE ${_fuzz_core_flags})
  endif()
endforeach()

foreach(_name IN ITEMS validate bind_deform)
  set(_exe fuzz_core_${_name})
  add_executable(${_exe} fuzz_${_name}.cpp)
  target_link_libraries(${_exe} PRIVATE handsculpt::core)
  target_compile_options(${_exe} PRIVATE ${_fuzz_flags})
  target_link_options(${_exe} PRIVATE ${_fuzz_flags})
  if(HANDSCULPT_FUZZ_ENGINE STREQUAL "libfuzzer")
    target_compile_options(${_exe} PRIVATE -fsanitize=fuzzer)
    target_link_options(${_exe} PRIVATE -fsanitize=fuzzer)
  else()
    target_sources(${_exe} PRIVATE driver.cpp)
  endif()
endforeach()
