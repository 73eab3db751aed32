add_executable(pelt-cli main.cpp cmd_compare.cpp cmd_evaluate.cpp cmd_outputs.cpp cmd_orientation.cpp cmd_depth.cpp cmd_groom.cpp cmd_render.cpp cmd_prepare.cpp cmd_project.cpp cli_common.cpp)
target_link_libraries(pelt-cli PRIVATE pelt_core CLI11::CLI11 nlohmann_json::nlohmann_json)
install(TARGETS pelt-cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
