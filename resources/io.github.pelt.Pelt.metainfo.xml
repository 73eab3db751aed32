<?xml version="1.0" encoding="UTF-8"?>
<!-- AppStream metadata of the Pelt desktop application (validated by appstreamcli in the
     package test, tests/package/test_package.sh). -->
<component type="desktop-application">
  <id>io.github.pelt.Pelt</id>
  <metadata_license>CC0-1.0</metadata_license>
  <project_license>MIT</project_license>
  <name>Pelt</name>
  <summary>Paint fur directly into photographs</summary>
  <developer_name>The Pelt developers</developer_name>
  <description>
    <p>
      Pelt paints fur into a photo: open a picture of a cat, a cushion or a portrait, paint brush
      strokes, and hair grows where you paint, following the stroke and the shape of the object.
      Pelt estimates the object's relief and the scene's lights from the photo itself, previews the
      hairs live while you paint, and renders the final picture with physically based hair
      shading, composited back into the photo.
    </p>
    <ul>
      <li>Fur that follows the direction of the photo's own strands, or your strokes</li>
      <li>Layered projects that other painting programs open as OpenRaster images</li>
      <li>Renders as EXR and PNG, grooms as USD curves for other 3D tools</li>
      <li>A command-line tool, pelt-cli, for scripts and render farms</li>
    </ul>
  </description>
  <launchable type="desktop-id">io.github.pelt.Pelt.desktop</launchable>
  <categories>
    <category>Graphics</category>
  </categories>
  <keywords>
    <keyword>fur</keyword>
    <keyword>hair</keyword>
    <keyword>photo</keyword>
    <keyword>paint</keyword>
  </keywords>
  <provides>
    <binary>pelt</binary>
    <binary>pelt-cli</binary>
    <mediatype>application/x-pelt-project</mediatype>
    <mediatype>image/openraster</mediatype>
  </provides>
  <content_rating type="oars-1.1"/>
  <releases>
    <release version="0.1.0" date="2026-12-25">
      <description>
        <p>The first release: painting, rendering, projects, USD grooms and farm rendering.</p>
      </description>
    </release>
  </releases>
</component>
