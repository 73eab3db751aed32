#!/usr/bin/env bash
# The Debian package (cmake/Packaging.cmake, README.md "Installing the package"): cpack builds it, its dependencies
# are the libraries the binaries link (dpkg-shlibdeps), its desktop entry, AppStream metadata and
# MIME type pass their validators, and pelt-cli renders an example from the installed files, the
# same pixels as the build tree's. Installed into a scratch root (dpkg -x: no maintainer scripts,
# nothing outside the folder touched).
# Usage: test_package.sh BUILD_DIR PELT_CLI
build=$1 cli=$2
source "$(dirname "$0")/../cli/lib.sh"

for tool in cpack dpkg-deb dpkg-shlibdeps desktop-file-validate appstreamcli update-mime-database idiff; do
    command -v "$tool" >/dev/null 2>&1 || { bad "$tool not found (scripts/install-deps.sh installs it)"; finish; exit 1; }
done

# Built from the build tree's install rules, into a folder of its own.
cpack -G DEB -B "$tmp/deb" --config "$build/CPackConfig.cmake" >"$tmp/cpack.log" 2>&1 && ok || bad "cpack: $(tail -n 20 "$tmp/cpack.log")"
deb=$(ls "$tmp"/deb/pelt_*_*.deb 2>/dev/null | head -n 1)
[ -f "$deb" ] && ok || { bad "no pelt_VERSION_ARCH.deb in $(ls "$tmp/deb")"; finish; exit 1; }
[ "$(dpkg-deb -f "$deb" Package)" = "pelt" ] && ok || bad "package name: $(dpkg-deb -f "$deb" Package)"
depends=$(dpkg-deb -f "$deb" Depends)
for lib in libembree3 libopenimageio libopencv-core libqt6widgets6 libtbb libzip; do
    grep -q "$lib" <<<"$depends" && ok || bad "Depends lacks $lib (shlibdeps): $depends"
done
contents=$(dpkg-deb -c "$deb" | awk '{print $6}')
for f in usr/bin/pelt usr/bin/pelt-cli usr/share/applications/io.github.pelt.Pelt.desktop \
    usr/share/metainfo/io.github.pelt.Pelt.metainfo.xml usr/share/mime/packages/io.github.pelt.Pelt.xml \
    usr/share/icons/hicolor/scalable/apps/io.github.pelt.Pelt.svg usr/share/pelt/examples/dog_cushion.pelt \
    usr/share/pelt/examples/MANIFEST.tsv usr/share/pelt/scripts/farm-slurm.sh usr/share/doc/pelt/copyright; do
    grep -qx "./$f" <<<"$contents" && ok || bad "the package lacks /$f"
done

root=$tmp/root
dpkg -x "$deb" "$root" && ok || bad "dpkg -x"
share=$root/usr/share

# Desktop integration: the validators the distributions use.
desktop-file-validate "$share/applications/io.github.pelt.Pelt.desktop" >"$tmp/v" 2>&1 && ok || bad "desktop-file-validate: $(cat "$tmp/v")"
grep -q "^MimeType=.*application/x-pelt-project;" "$share/applications/io.github.pelt.Pelt.desktop" && ok || bad "the desktop entry does not claim .pelt projects"
appstreamcli validate --no-net "$share/metainfo/io.github.pelt.Pelt.metainfo.xml" >"$tmp/v" 2>&1 && ok || bad "appstreamcli validate: $(cat "$tmp/v")"
grep -q "<launchable type=\"desktop-id\">io.github.pelt.Pelt.desktop</launchable>" "$share/metainfo/io.github.pelt.Pelt.metainfo.xml" && ok ||
    bad "the metainfo does not launch the desktop entry"
# The MIME type, compiled as the system's database would be: *.pelt is a Pelt project, a kind of
# OpenRaster image.
mkdir -p "$tmp/mime/packages" && cp "$share/mime/packages/io.github.pelt.Pelt.xml" "$tmp/mime/packages/"
update-mime-database "$tmp/mime" >"$tmp/v" 2>&1 && ok || bad "update-mime-database: $(cat "$tmp/v")"
grep -q ":application/x-pelt-project:\*\.pelt" "$tmp/mime/globs2" && ok || bad "globs2: $(cat "$tmp/mime/globs2" 2>&1)"
grep -qx "application/x-pelt-project image/openraster" "$tmp/mime/subclasses" && ok || bad "subclasses: $(cat "$tmp/mime/subclasses" 2>&1)"

# The installed pelt-cli renders an installed example, as the build tree's does.
"$root/usr/bin/pelt-cli" --version >"$tmp/out.txt" 2>&1 && grep -q "pelt-cli" "$tmp/out.txt" && ok || bad "--version: $(cat "$tmp/out.txt")"
expect_rc 0 "the installed pelt-cli renders an installed example" -- "$root/usr/bin/pelt-cli" render "$share/pelt/examples/dog_cushion.pelt" --spp 1 -o "$tmp/installed.exr"
expect_rc 0 "the build tree's pelt-cli" -- "$cli" render "$share/pelt/examples/dog_cushion.pelt" --spp 1 -o "$tmp/built.exr"
idiff -fail 0 -warn 0 "$tmp/built.exr" "$tmp/installed.exr" >"$tmp/v" 2>&1 && ok || bad "the installed render differs: $(tail -n 5 "$tmp/v")"
# The installed farm script finds its neighbour and prints the regions.
PELT_CLI="$root/usr/bin/pelt-cli" bash "$share/pelt/scripts/farm-regions.sh" "$share/pelt/examples/dog_cushion.pelt" 2x1 "$tmp/parts" >"$tmp/jobs" 2>"$tmp/v" &&
    [ "$(wc -l <"$tmp/jobs")" -eq 2 ] && ok || bad "the installed farm-regions.sh: $(cat "$tmp/v")"
# The app starts from the installed files (offscreen: no display here) and says its version.
QT_QPA_PLATFORM=offscreen "$root/usr/bin/pelt" --version >"$tmp/out.txt" 2>&1 && grep -q "0\." "$tmp/out.txt" && ok || bad "pelt --version: $(cat "$tmp/out.txt")"
finish
