# awm_scenario: the world as data: scene and map model, map index, the
# scenario generator and its checks, the IDM/MOBIL traffic simulator that
# drives it, comfort signals, HDF5 scene files. Plain C++.
awm_add_library(awm_scenario
  SOURCES
    benchmarks.cpp
    comfort.cpp
    dataset_checks.cpp
    dataset_reader.cpp
    dataset_summary.cpp
    dataset_writer.cpp
    map_builder.cpp
    map_index.cpp
    scenario_checks.cpp
    scenario_generator.cpp
    scene.cpp
    signal_ahead.cpp
    suite_manifest.cpp
    synthetic_scenes.cpp
    traffic_sim.cpp
  DEPS
    awm_core)
