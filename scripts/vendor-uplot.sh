#!/usr/bin/env bash
# Re-vendor uPlot (the HMI's chart library) from the npm registry into the package.
#
#   scripts/vendor-uplot.sh [VERSION]      (default: the version in VERSION below)
#
# The HMI loads no file from the internet at run time: the minified IIFE build, its CSS and its
# licence are copied into src/gluedose/hmi/static/vendor/uplot/, with a VERSION file naming the
# release and the SHA-256 of each file as npm delivered it. Needs node + npm.
set -euo pipefail
VERSION="${1:-1.6.32}"
here="$(cd "$(dirname "$0")/.." && pwd)"
dest="$here/src/gluedose/hmi/static/vendor/uplot"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
(cd "$tmp" && npm pack --silent "uplot@$VERSION" > /dev/null)
tar -xzf "$tmp"/uplot-"$VERSION".tgz -C "$tmp"
pkg="$tmp/package"
got="$(node -p "require('$pkg/package.json').version")"
if [ "$got" != "$VERSION" ]; then
  echo "vendor-uplot: npm gave uplot $got, expected $VERSION" >&2
  exit 1
fi
mkdir -p "$dest"
cp "$pkg/dist/uPlot.iife.min.js" "$dest/uPlot.iife.min.js"
cp "$pkg/dist/uPlot.min.css" "$dest/uPlot.min.css"
cp "$pkg/LICENSE" "$dest/LICENSE"
{
  echo "uplot $VERSION (npm registry: npm pack uplot@$VERSION)"
  echo "licence: $(node -p "require('$pkg/package.json').license")"
  (cd "$dest" && sha256sum uPlot.iife.min.js uPlot.min.css LICENSE)
} > "$dest/VERSION"
echo "vendored uplot $VERSION into $dest"
