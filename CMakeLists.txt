cmake_minimum_required(VERSION 3.18)
project(awm VERSION 0.1.0 LANGUAGES C CXX)

option(AWM_BUILD_TESTS "Build the GoogleTest suites" ON)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

add_compile_options(-Wall -Wextra -Wpedantic)

find_package(Threads REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(fmt REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(Torch REQUIRED)

# awm_add_library(NAME SOURCES... [DEPS ...]): one static library per folder.
function(awm_add_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PUBLIC ${ARG_DEPS})
endfunction()

# One static library per folder, in dependency order (DESIGN.md 2):
# core <- scenario <- rollout <- sim, rollout <- models, sim + models <- planner,
# models + rollout + losses <- awm, everything <- train <- cli.
add_subdirectory(core)
add_subdirectory(scenario)
add_subdirectory(rollout)
add_subdirectory(sim)
add_subdirectory(losses)
add_subdirectory(models)
add_subdirectory(planner)
add_subdirectory(awm)
add_subdirectory(train)
add_subdirectory(cli)

if(AWM_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  # build_test(FILE DEPS...): one GoogleTest binary per test file.
  function(build_test src)
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE ${ARGN} GTest::gtest GTest::gtest_main)
    target_compile_definitions(${name} PRIVATE
      AWM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
      AWM_CLI_PATH="$<TARGET_FILE:awm>")
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
  endfunction()
  add_subdirectory(tests)
endif()
