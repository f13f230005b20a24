# awm_rollout: scenes, maps, scenario generation, dataset I/O and (later) the
# rollout engine and closed-loop simulator. Plain C++: no torch headers here.
awm_add_library(awm_rollout
  SOURCES
    closed_loop.cpp
    comfort.cpp
    config.cpp
    dataset.cpp
    geometry.cpp
    map_builder.cpp
    map_index.cpp
    motion_tokens.cpp
    nuplan_metrics.cpp
    open_loop.cpp
    progress.cpp
    run_directory.cpp
    scenario_checks.cpp
    token_rollout.cpp
    scene.cpp
    scenario_generator.cpp
    traffic_sim.cpp
    utility.cpp
  DEPS
    yaml-cpp fmt::fmt Threads::Threads ${HDF5_C_LIBRARIES})
target_include_directories(awm_rollout PUBLIC ${HDF5_INCLUDE_DIRS})
