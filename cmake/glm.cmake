# GLM (header-only, MIT licensed) for CMakeLists.txt: the installed package where there is one
# (Debian's libglm-dev, Homebrew's glm, vcpkg), else the pinned release below, downloaded at
# configure time and checked against its hash. So an sdist builds on any machine with a C++17
# compiler and network, and cibuildwheel's runners need no package manager for it. Offline, point
# -DFETCHCONTENT_SOURCE_DIR_GLM=DIR at an unpacked GLM instead.
find_package(glm CONFIG QUIET)
if(NOT glm_FOUND)
  if(POLICY CMP0135)  # the files get the time of extraction (no warning from CMake >= 3.24)
    cmake_policy(SET CMP0135 NEW)
  endif()
  include(FetchContent)
  if(FETCHCONTENT_SOURCE_DIR_GLM)
    message(STATUS "GLM: no installed package found; using ${FETCHCONTENT_SOURCE_DIR_GLM}")
  else()
    message(STATUS "GLM: no installed package found; using GLM 1.0.2 from github.com/g-truc/glm")
  endif()
  # The hash is that of GitHub's archive of the tag. It was not downloaded where this was
  # written (no access to GitHub); it was reproduced from a clone of g-truc/glm instead:
  # `git archive --format=tar --prefix=glm-1.0.2/ 1.0.2 | gzip -cn | sha256sum`.
  FetchContent_Declare(glm
    URL https://github.com/g-truc/glm/archive/refs/tags/1.0.2.tar.gz
    URL_HASH SHA256=19edf2e860297efab1c74950e6076bf4dad9de483826bc95e2e0f2c758a43f65
    # A folder the archive does not have: only the headers are used, GLM's own CMake project
    # (its optional compiled library, its install rules) is not added to this build.
    SOURCE_SUBDIR handsculpt-headers-only)
  FetchContent_MakeAvailable(glm)
  add_library(glm::glm INTERFACE IMPORTED)
  target_include_directories(glm::glm INTERFACE "${glm_SOURCE_DIR}")
endif()
