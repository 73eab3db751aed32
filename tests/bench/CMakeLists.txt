# Benchmarks: built with the project, never run by ctest. See docs/performance.md for how to run them.
find_package(benchmark REQUIRED)
add_executable(bench_depth bench_depth.cpp)
target_link_libraries(bench_depth PRIVATE pelt_core benchmark::benchmark ${OpenCV_LIBS})
target_compile_definitions(bench_depth PRIVATE PELT_EXAMPLES="${PROJECT_SOURCE_DIR}/examples")

add_executable(bench_groom bench_groom.cpp)
target_link_libraries(bench_groom PRIVATE pelt_core benchmark::benchmark ${OpenCV_LIBS})
target_compile_definitions(bench_groom PRIVATE PELT_EXAMPLES="${PROJECT_SOURCE_DIR}/examples")

add_executable(bench_render bench_render.cpp)
target_link_libraries(bench_render PRIVATE pelt_core ${OpenCV_LIBS})
target_compile_definitions(bench_render PRIVATE PELT_EXAMPLES="${PROJECT_SOURCE_DIR}/examples")

# The app's live preview (needs OpenGL: run under xvfb-run, see the file's header).
if(PELT_BUILD_APP)
  add_executable(bench_preview bench_preview.cpp)
  target_link_libraries(bench_preview PRIVATE pelt_app_lib ${OpenCV_LIBS})
  target_compile_definitions(bench_preview PRIVATE PELT_EXAMPLES="${PROJECT_SOURCE_DIR}/examples")
  set_target_properties(bench_preview PROPERTIES AUTOMOC ON)
endif()
