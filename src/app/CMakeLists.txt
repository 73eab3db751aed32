# pelt: the Qt 6 desktop app. The windows live in pelt_app_lib so tests/app can drive them.
add_library(pelt_app_lib STATIC
  qt_image.cpp
  image_view.cpp
  orbit_view.cpp
  depth_panel.cpp
  depth_views.cpp
  main_window.cpp
  theme.cpp
  paint_session.cpp
  hair_canvas.cpp
  brush_panel.cpp
  render_panel.cpp
  layers_panel.cpp
  lights_panel.cpp
  start_page.cpp
  ${PROJECT_SOURCE_DIR}/resources/resources.qrc
)
target_include_directories(pelt_app_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pelt_app_lib PUBLIC pelt_core Qt6::Widgets Qt6::Concurrent Qt6::OpenGL Qt6::OpenGLWidgets)
set_target_properties(pelt_app_lib PROPERTIES AUTOMOC ON AUTORCC ON)
# The start page lists the source tree's examples when run from a build tree (an installed pelt
# reads share/pelt/examples).
target_compile_definitions(pelt_app_lib PRIVATE PELT_SOURCE_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")

add_executable(pelt main.cpp)
target_link_libraries(pelt PRIVATE pelt_app_lib)
set_target_properties(pelt PROPERTIES AUTOMOC ON)
install(TARGETS pelt RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# Desktop integration under the application's reverse-DNS id: the launcher entry, the icon, the
# MIME type of .pelt projects (a sub-class of image/openraster) and the AppStream metadata.
set(PELT_APP_ID io.github.pelt.Pelt)
install(FILES ${PROJECT_SOURCE_DIR}/resources/${PELT_APP_ID}.desktop DESTINATION ${CMAKE_INSTALL_DATADIR}/applications)
install(FILES ${PROJECT_SOURCE_DIR}/resources/icons/pelt.svg
        DESTINATION ${CMAKE_INSTALL_DATADIR}/icons/hicolor/scalable/apps RENAME ${PELT_APP_ID}.svg)
install(FILES ${PROJECT_SOURCE_DIR}/resources/${PELT_APP_ID}.mime.xml
        DESTINATION ${CMAKE_INSTALL_DATADIR}/mime/packages RENAME ${PELT_APP_ID}.xml)
install(FILES ${PROJECT_SOURCE_DIR}/resources/${PELT_APP_ID}.metainfo.xml DESTINATION ${CMAKE_INSTALL_DATADIR}/metainfo)

# The example projects, for the start page of an installed pelt.
file(GLOB PELT_EXAMPLE_PROJECTS ${PROJECT_SOURCE_DIR}/examples/*.pelt)
install(FILES ${PELT_EXAMPLE_PROJECTS} ${PROJECT_SOURCE_DIR}/examples/MANIFEST.tsv DESTINATION ${CMAKE_INSTALL_DATADIR}/pelt/examples)
