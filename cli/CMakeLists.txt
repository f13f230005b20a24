# The `awm` executable: argument parsing and one file per command; the work
# happens in the libraries.
foreach(cfg quickstart smoke standard paper)
  string(TOUPPER ${cfg} CFG)
  file(READ ${PROJECT_SOURCE_DIR}/configs/${cfg}.yaml AWM_${CFG}_YAML)
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/configs/${cfg}.yaml)
endforeach()
configure_file(embedded_configs.h.in ${CMAKE_CURRENT_BINARY_DIR}/embedded_configs.h @ONLY)

# The resolved config (sections, embedded configs, validation): the `awm`
# executable's and the config fuzz target's.
add_library(awm_cli_config STATIC awm_config.cpp)
target_include_directories(awm_cli_config PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(awm_cli_config PUBLIC awm_train)

add_executable(awm
  main.cpp
  bench_command.cpp
  dagger_command.cpp
  dataset_command.cpp
  eval_command.cpp
  eval_world_command.cpp
  experiment.cpp
  export_command.cpp
  finetune_command.cpp
  generate_command.cpp
  pretrain_command.cpp
  probe_command.cpp
  select_hard_command.cpp
  stage_a_command.cpp
  stage_b_command.cpp
  tokenize_command.cpp)
target_include_directories(awm PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(awm PRIVATE awm_cli_config)
