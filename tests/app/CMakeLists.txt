# The desktop app's window, driven offscreen through QTest (no display, no GL).
find_package(Qt6 REQUIRED COMPONENTS Test)

add_executable(test_app_window test_app_window.cpp)
target_link_libraries(test_app_window PRIVATE pelt_app_lib Qt6::Test)
set_target_properties(test_app_window PROPERTIES AUTOMOC ON)
add_test(NAME app_window COMMAND test_app_window)
set_tests_properties(app_window PROPERTIES ENVIRONMENT "QT_QPA_PLATFORM=offscreen" TIMEOUT 120)

# The executable itself starts and parses its command line.
add_test(NAME app_version COMMAND pelt --version)
set_tests_properties(app_version PROPERTIES ENVIRONMENT "QT_QPA_PLATFORM=offscreen"
                     PASS_REGULAR_EXPRESSION "Pelt ${PROJECT_VERSION}")
