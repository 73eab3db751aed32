find_package(Catch2 2.13 REQUIRED)
include(Catch)

# One shared Catch2 main keeps each test file quick to compile.
add_library(pelt_test_main STATIC support/test_main.cpp support/test_support.cpp)
target_include_directories(pelt_test_main PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_link_libraries(pelt_test_main PUBLIC Catch2::Catch2 pelt_core)
target_compile_definitions(pelt_test_main PUBLIC
  PELT_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data"
  PELT_EXAMPLES="${PROJECT_SOURCE_DIR}/examples")

add_executable(pelt_core_tests
  core/test_image_io.cpp
  core/test_bilateral.cpp
  core/test_depth.cpp
  core/test_depth_view.cpp
  core/test_parallel.cpp
  core/test_document.cpp
  core/test_groom.cpp
  core/test_pipeline.cpp
  core/test_image_edit.cpp
  core/test_parameters.cpp
  core/test_image_metrics.cpp
  core/test_mesh.cpp
  core/test_render.cpp
  core/test_shading.cpp
  core/test_fibre_scattering.cpp
  core/test_lighting.cpp
  core/test_project.cpp
  core/test_autosave.cpp
  core/test_hardening.cpp
  core/test_strands.cpp
  core/test_plate.cpp
  core/test_scene_fit.cpp
  core/project_fixture.cpp
)
target_link_libraries(pelt_core_tests PRIVATE pelt_test_main OpenImageIO::OpenImageIO PkgConfig::LIBZIP pugixml::pugixml)
# The save tests kill or starve this helper mid-save (tests/core/save_helper.cpp).
add_executable(pelt_save_helper core/save_helper.cpp)
target_link_libraries(pelt_save_helper PRIVATE pelt_core)
add_dependencies(pelt_core_tests pelt_save_helper)
target_compile_definitions(pelt_core_tests PRIVATE PELT_SAVE_HELPER="$<TARGET_FILE:pelt_save_helper>")
# -w NoTests: a test name that matches nothing (Catch reads ',' in a name as "or") fails loudly.
catch_discover_tests(pelt_core_tests TEST_PREFIX "core: " EXTRA_ARGS -w NoTests)

# Memory while reading documents: its own executable, since it replaces operator new to count.
add_executable(pelt_parse_memory_tests core/test_parse_memory.cpp)
target_link_libraries(pelt_parse_memory_tests PRIVATE pelt_test_main)
catch_discover_tests(pelt_parse_memory_tests TEST_PREFIX "core: " EXTRA_ARGS -w NoTests)

# The layering: no Qt header in the engine (include/, src/core), no OpenCV header in the app.
add_test(NAME "layers: core has no Qt, the app no OpenCV"
         COMMAND ${CMAKE_COMMAND} -DROOT=${PROJECT_SOURCE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/check_no_qt.cmake)

# pelt-cli end to end: exit codes, outputs, --json, --help.
add_test(NAME "cli: depth end to end"
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_cli_depth.sh $<TARGET_FILE:pelt-cli>
                 ${PROJECT_SOURCE_DIR}/examples ${CMAKE_CURRENT_SOURCE_DIR}/data)

add_test(NAME "cli: groom end to end"
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_cli_groom.sh $<TARGET_FILE:pelt-cli>
                 ${PROJECT_SOURCE_DIR}/examples ${CMAKE_CURRENT_SOURCE_DIR}/data)

add_test(NAME "cli: a groom as USD BasisCurves, read back, its camera on the plate (issue 34)"
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_cli_usd.sh $<TARGET_FILE:pelt-cli> ${PROJECT_SOURCE_DIR}/examples)

add_test(NAME "cli: an OpenRaster file from another program opens as a new document (issue 34)"
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_cli_openraster.sh $<TARGET_FILE:pelt-cli> ${PROJECT_SOURCE_DIR}/examples)

# The Debian package: built with cpack from this build tree, validated, installed into a scratch
# root and rendering from there. Serial: cpack installs the whole project into its own folder.
add_test(NAME "package: the .deb builds, validates, installs and renders (issue 34)"
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/package/test_package.sh ${PROJECT_BINARY_DIR} $<TARGET_FILE:pelt-cli>)
set_tests_properties("package: the .deb builds, validates, installs and renders (issue 34)" PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE)

add_test(NAME "cli: render end to end"
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_cli_render.sh $<TARGET_FILE:pelt-cli> ${PROJECT_SOURCE_DIR}/examples)

# The fuzz corpus (tests/fuzz/corpus) replayed through the fuzz target's function, built with gcc.
add_executable(pelt_fuzz_replay fuzz/replay_main.cpp fuzz/fuzz_project.cpp)
target_link_libraries(pelt_fuzz_replay PRIVATE pelt_core PkgConfig::LIBZIP)
add_test(NAME "fuzz corpus replays without a crash" COMMAND pelt_fuzz_replay ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus)
add_executable(pelt_fuzz_replay_document fuzz/replay_main.cpp fuzz/fuzz_document.cpp)
target_link_libraries(pelt_fuzz_replay_document PRIVATE pelt_core)
add_test(NAME "fuzz document corpus replays without a crash"
         COMMAND pelt_fuzz_replay_document ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus-document)
add_executable(pelt_fuzz_replay_mesh fuzz/replay_main.cpp fuzz/fuzz_mesh.cpp)
target_link_libraries(pelt_fuzz_replay_mesh PRIVATE pelt_core)
add_test(NAME "fuzz mesh corpus replays without a crash"
         COMMAND pelt_fuzz_replay_mesh ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus-mesh)
add_executable(pelt_fuzz_replay_images fuzz/replay_main.cpp fuzz/fuzz_images.cpp)
target_link_libraries(pelt_fuzz_replay_images PRIVATE pelt_core)
add_test(NAME "fuzz image corpus replays without a crash"
         COMMAND pelt_fuzz_replay_images ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus-images)

add_test(NAME "cli: project files end to end"
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_cli_project.sh $<TARGET_FILE:pelt-cli> ${PROJECT_SOURCE_DIR}/examples)

add_test(NAME "cli: compare metrics and evaluate (issue 14)"
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_cli_evaluate.sh $<TARGET_FILE:pelt-cli> ${PROJECT_SOURCE_DIR}/examples
                 ${CMAKE_CURRENT_SOURCE_DIR}/data)

add_test(NAME "cli: render regions on a farm, assembled with oiiotool, and prepared once (issues 15, 34)"
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_cli_farm.sh $<TARGET_FILE:pelt-cli> ${PROJECT_SOURCE_DIR}/examples
                 ${PROJECT_SOURCE_DIR}/scripts)

# The same on a Slurm cluster: prepare, the regions' job array, assemble (scripts/farm-slurm.sh), on
# a private one-node cluster on localhost that the test starts and stops (scripts/slurm-local.sh).
# Skipped (77) only when not root and no cluster can be started; serial: it starts daemons and
# renders on every core.
add_test(NAME "cli: render regions on a Slurm cluster, prepared once, assembled with oiiotool (issue 34)"
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_cli_farm_slurm.sh $<TARGET_FILE:pelt-cli> ${PROJECT_SOURCE_DIR}/examples
                 ${PROJECT_SOURCE_DIR}/scripts)
set_tests_properties("cli: render regions on a Slurm cluster, prepared once, assembled with oiiotool (issue 34)" PROPERTIES
                     SKIP_RETURN_CODE 77 TIMEOUT 300 RUN_SERIAL TRUE)

add_test(NAME "cli: the fur's strands against the photo's (issue 30)"
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_cli_strands.sh $<TARGET_FILE:pelt-cli> ${PROJECT_SOURCE_DIR}/examples)

add_test(NAME "cli: hostile input (issue 11)"
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_cli_hardening.sh $<TARGET_FILE:pelt-cli> ${PROJECT_SOURCE_DIR}/examples)

if(PELT_BUILD_APP)
  add_subdirectory(app)
endif()
if(PELT_BUILD_BENCH)
  add_subdirectory(bench)
endif()
