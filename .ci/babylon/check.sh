#!/usr/bin/env bash
# Load a bake's ibl.gltf in Babylon.js (headless Chromium, software WebGL) and screenshot it:
#   bash .ci/babylon/check.sh BAKE_DIR OUT_PREFIX
# writes OUT_PREFIX_lh.png and OUT_PREFIX_rh.png (Babylon's default left-handed scene and a
# right-handed one) and prints what Babylon loaded (cube size, lodGenerationScale, SH l00).
# Needs Debian's chromium (apt install chromium) and npm; not part of .ci/run (Chromium is
# large), run by hand when the glTF export changes.
set -euo pipefail
cd "$(dirname "$0")/../.."
bake="$(realpath "$1")"; out="$(realpath -m "$2")"
work="target/babylon"
mkdir -p "$work"
if [ ! -d "$work/node_modules/babylonjs-loaders" ]; then
  npm install --prefix "$work" --no-save --no-audit --no-fund babylonjs@9 babylonjs-loaders@9 playwright-core@1 >/dev/null
fi
cp .ci/babylon/page.html .ci/babylon/run.mjs "$work/"
rm -rf "$work/bake" && cp -r "$bake" "$work/bake"
port=$((20000 + RANDOM % 20000))
(cd "$work" && exec python3 -m http.server "$port" --bind 127.0.0.1 >/dev/null 2>&1) &
server=$!
trap 'kill $server' EXIT
sleep 1
(cd "$work" && node run.mjs "http://127.0.0.1:$port/page.html" "${out}_lh.png")
(cd "$work" && node run.mjs "http://127.0.0.1:$port/page.html?rh=1" "${out}_rh.png")
