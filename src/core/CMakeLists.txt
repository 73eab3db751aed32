# pelt_core: the engine. No Qt anywhere below include/ or src/core (checked by a test).
add_library(pelt_core
  error.cpp
  image.cpp
  image_io.cpp
  parallel.cpp
  bilateral.cpp
  highlights.cpp
  depth.cpp
  depth_view.cpp
  document.cpp
  document_json.cpp
  bezier.cpp
  groom.cpp
  hair_export.cpp
  usd_export.cpp
  atomic_file.cpp
  pipeline.cpp
  hair_preview.cpp
  render.cpp
  render/camera.cpp
  render/compositor.cpp
  render/dual_fit.cpp
  render/fibre_radiance.cpp
  render/fibre_shadows.cpp
  render/frame.cpp
  render/fur_maps.cpp
  render/hair_bsdf.cpp
  render/lighting.cpp
  render/photo_shadow.cpp
  render/ray_scene.cpp
  render/reuse.cpp
  render/shadow_walks.cpp
  render/tiles.cpp
  scene_fit.cpp
  shading.cpp
  fibre_scattering.cpp
  fidelity.cpp
  plate.cpp
  orientation.cpp
  lighting.cpp
  project.cpp
  autosave.cpp
  image_edit.cpp
  parameters.cpp
  image_metrics.cpp
  mesh.cpp
  evaluation.cpp
)
add_library(pelt::core ALIAS pelt_core)
target_include_directories(pelt_core PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# The renderer's parts (src/core/render/) include each other and the core's private headers by
# their paths under src/core.
target_include_directories(pelt_core PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pelt_core
  PUBLIC Threads::Threads nlohmann_json::nlohmann_json
  PRIVATE OpenImageIO::OpenImageIO ZLIB::ZLIB TBB::tbb embree PkgConfig::LIBZIP pugixml::pugixml ${OpenCV_LIBS})
target_compile_definitions(pelt_core PUBLIC PELT_VERSION="${PROJECT_VERSION}")
set_target_properties(pelt_core PROPERTIES POSITION_INDEPENDENT_CODE ON)
