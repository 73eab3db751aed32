<?xml version="1.0" encoding="UTF-8"?>
<!-- Pelt's project files (docs/file-format.md): OpenRaster zips with Pelt's document inside, so
     they are a kind of image/openraster that other painting programs open too. -->
<mime-info xmlns="http://www.freedesktop.org/standards/shared-mime-info">
  <mime-type type="application/x-pelt-project">
    <comment>Pelt project</comment>
    <sub-class-of type="image/openraster"/>
    <generic-icon name="image-x-generic"/>
    <glob pattern="*.pelt" weight="60"/>
  </mime-type>
</mime-info>
