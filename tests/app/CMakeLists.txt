# The desktop app's window, driven offscreen through QTest (no display, no GL).
find_package(Qt6 REQUIRED COMPONENTS Test)

# Qt warns at start-up when there is no login session's runtime directory (CI, containers);
# a private one keeps the test's console free of warnings that are not the app's.
set(PELT_APP_TEST_RUNTIME_DIR ${CMAKE_CURRENT_BINARY_DIR}/xdg-runtime)
file(MAKE_DIRECTORY ${PELT_APP_TEST_RUNTIME_DIR})
file(CHMOD ${PELT_APP_TEST_RUNTIME_DIR} DIRECTORY_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE)
set(PELT_APP_TEST_ENV "QT_QPA_PLATFORM=offscreen;XDG_RUNTIME_DIR=${PELT_APP_TEST_RUNTIME_DIR}")

add_executable(test_app_window test_app_window.cpp)
target_link_libraries(test_app_window PRIVATE pelt_app_lib Qt6::Test)
set_target_properties(test_app_window PROPERTIES AUTOMOC ON)
add_test(NAME app_window COMMAND test_app_window)
# Alone (RUN_SERIAL): its watch of the window's longest wait while a 2 M-hair project saves
# measures the app, not another test sharing the two cores.
set_tests_properties(app_window PROPERTIES ENVIRONMENT "${PELT_APP_TEST_ENV}" TIMEOUT 400 RUN_SERIAL TRUE)

# The executable itself starts and parses its command line.
add_test(NAME app_version COMMAND pelt --version)
set_tests_properties(app_version PROPERTIES ENVIRONMENT "${PELT_APP_TEST_ENV}"
                     PASS_REGULAR_EXPRESSION "^Pelt ${PROJECT_VERSION}")

# The painting canvas needs OpenGL 3.3: under Xvfb with the xcb platform and Mesa's llvmpipe.
find_program(XVFB_RUN xvfb-run)
function(pelt_gl_test name source)
  add_executable(${source} ${source}.cpp)
  target_link_libraries(${source} PRIVATE pelt_app_lib Qt6::Test)
  set_target_properties(${source} PROPERTIES AUTOMOC ON)
  target_compile_definitions(${source} PRIVATE PELT_CLI="$<TARGET_FILE:pelt-cli>" PELT_EXAMPLES="${PROJECT_SOURCE_DIR}/examples")
  add_dependencies(${source} pelt-cli)
  if(XVFB_RUN)
    add_test(NAME ${name} COMMAND ${XVFB_RUN} -a -s "-screen 0 1280x1024x24" $<TARGET_FILE:${source}>)
    set_tests_properties(${name} PROPERTIES
      ENVIRONMENT "QT_QPA_PLATFORM=xcb;LIBGL_ALWAYS_SOFTWARE=1;XDG_RUNTIME_DIR=${PELT_APP_TEST_RUNTIME_DIR}" TIMEOUT 300)
  else()
    message(WARNING "xvfb-run not found: the OpenGL test ${name} is not registered")
  endif()
endfunction()
pelt_gl_test(app_paint_canvas test_paint_canvas)
# The live preview against the final render on the example projects.
pelt_gl_test(app_preview_look test_preview_look)
# Issue 15: the canvas's tiles, levels of detail and progressive drawing.
pelt_gl_test(app_canvas_tiles test_canvas_tiles)
