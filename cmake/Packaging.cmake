# The Debian package (CPack's DEB generator): pelt and pelt-cli, the examples, the farm scripts and
# the desktop integration, installed under /usr. Its runtime dependencies are found from the
# binaries by dpkg-shlibdeps (dpkg-dev), so the package asks for exactly the libraries it links.
#   cmake --build build/release && (cd build/release && cpack -G DEB)   ->  pelt_VERSION_ARCH.deb
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME pelt)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_VENDOR "The Pelt developers")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "paint fur directly into photographs")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_MAINTAINER "The Pelt developers")
set(CPACK_DEBIAN_PACKAGE_SECTION graphics)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
# oiiotool assembles a farm's regions; Slurm's client submits them (scripts/farm-slurm.sh).
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "openimageio-tools")
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "slurm-client")
set(CPACK_PACKAGE_DESCRIPTION "Pelt paints fur into a photo: brush strokes grow hair that follows the stroke \
and the shape of the object, over a relief and lights estimated from the photo itself, previewed live and \
rendered with physically based hair shading composited into the photo. It includes the desktop application \
(pelt), the command-line tool (pelt-cli) for scripts and render farms, example projects and the farm scripts.")
include(CPack)
