cmake_minimum_required(VERSION 3.25)
project(Pelt VERSION 0.1.0 DESCRIPTION "Paint fur directly into photographs" LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(PELT_BUILD_APP "Build the Qt 6 desktop application" ON)
option(PELT_BUILD_TESTS "Build the Catch2 tests" ON)
option(PELT_BUILD_BENCH "Build the benchmarks in tests/bench (never run by ctest)" ON)

include(GNUInstallDirs)

find_package(Threads REQUIRED)
find_package(OpenImageIO CONFIG REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc)
find_package(TBB CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(embree 3 CONFIG REQUIRED)
# libzip through pkg-config: Debian's CMake config for it needs the zipcmp tools installed too.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip>=1.7)
find_package(pugixml CONFIG REQUIRED)

add_compile_options(-Wall -Wextra -Wno-unused-parameter -Wno-restrict)

add_subdirectory(src/core)
add_subdirectory(src/cli)
if(PELT_BUILD_APP)
  find_package(Qt6 6.4 REQUIRED COMPONENTS Core Gui Widgets Concurrent)
  add_subdirectory(src/app)
endif()

if(PELT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
