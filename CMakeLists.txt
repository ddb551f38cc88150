cmake_minimum_required(VERSION 3.25)
project(alicebench VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
include(GNUInstallDirs)  # install destinations (deploy/packaging/packaging.cmake)
# ccache, when installed, shares compiled objects between build trees (developers' machines).
find_program(ALICEBENCH_CCACHE ccache)
if(ALICEBENCH_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${ALICEBENCH_CCACHE})
  set(CMAKE_C_COMPILER_LAUNCHER ${ALICEBENCH_CCACHE})
endif()
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(ALICEBENCH_BUILD_TESTS "Build the test suite" ON)
option(ALICEBENCH_BUILD_BENCH "Build the benchmarks" ON)
set(ALICEBENCH_SANITIZE "" CACHE STRING "Sanitizers for every target, e.g. address;undefined or thread")

if(ALICEBENCH_SANITIZE)
  string(REPLACE ";" "," _san "${ALICEBENCH_SANITIZE}")
  add_compile_options(-fsanitize=${_san} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${_san})
endif()

find_package(Eigen3 3.4 REQUIRED CONFIG)
find_package(TBB REQUIRED CONFIG)
find_package(Protobuf REQUIRED)  # Debian's libprotobuf-dev has no CMake config: FindProtobuf
find_package(absl REQUIRED CONFIG)
find_package(nlohmann_json REQUIRED CONFIG)
find_package(tomlplusplus REQUIRED CONFIG)
find_package(CLI11 REQUIRED CONFIG)
find_package(SQLite3 REQUIRED)  # the server's store (server/store.cc)

# Warnings for our own code only (generated protobuf code is compiled without them).
set(ALICEBENCH_WARNINGS -Wall -Wextra -Wshadow=local -Wnon-virtual-dtor -Werror=return-type)

add_subdirectory(proto)
add_subdirectory(worker)
add_subdirectory(server)
add_subdirectory(client)

if(ALICEBENCH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(ALICEBENCH_BUILD_BENCH)
  add_subdirectory(bench)
endif()
include(deploy/packaging/packaging.cmake)  # install rules and the Debian package (cpack -G DEB)
