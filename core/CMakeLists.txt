# awm_core: infrastructure every library uses: typed config (YAML + --set),
# run directories, logging and progress bars, seeded RNG, SE(2) geometry,
# HDF5 handles, the heap policy of the executable. Plain C++.
awm_add_library(awm_core
  SOURCES
    config.cpp
    geometry.cpp
    host_allocator.cpp
    progress.cpp
    run_directory.cpp
  DEPS
    yaml-cpp fmt::fmt Threads::Threads ${HDF5_C_LIBRARIES})
target_include_directories(awm_core PUBLIC ${HDF5_INCLUDE_DIRS})
