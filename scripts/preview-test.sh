#!/usr/bin/env bash
# Drives the preview page (GET /) in headless Chromium: two skies set through the URL hash must
# load their PNG preview and give different screenshots.
#
#   scripts/preview-test.sh [SKYSERVE_BINARY] [--save DIR]
#
# Exit status: 0 passed, 1 failed, 77 skipped (no Chromium and none could be installed).
set -euo pipefail

bin=${1:-target/release/skyserve}
save=""
if [[ "${2:-}" == "--save" ]]; then save=${3:?--save needs a folder}; fi

browser=""
for b in chromium chromium-browser google-chrome; do
  if command -v "$b" >/dev/null 2>&1; then browser=$b; break; fi
done
if [[ -z "$browser" ]]; then
  if command -v apt-get >/dev/null 2>&1 && [[ $(id -u) == 0 ]]; then
    echo "preview-test: installing chromium with apt-get" >&2
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium) >&2 || true
  fi
  command -v chromium >/dev/null 2>&1 && browser=chromium
fi
if [[ -z "$browser" ]]; then
  echo "preview-test: SKIPPED: no Chromium, and it could not be installed" >&2
  exit 77
fi

work=$(mktemp -d)
server_pid=""
cleanup() {
  if [[ -n "$server_pid" ]]; then kill "$server_pid" 2>/dev/null || true; fi
  rm -rf "$work"
}
trap cleanup EXIT

"$bin" serve --addr 127.0.0.1:0 --no-prewarm >"$work/banner" 2>/dev/null &
server_pid=$!
for _ in $(seq 100); do
  grep -q "listening on" "$work/banner" 2>/dev/null && break
  sleep 0.1
done
addr=$(sed -n 's/.*listening on http:\/\/\([^ ]*\).*/\1/p' "$work/banner" | head -1)
if [[ -z "$addr" ]]; then echo "preview-test: the server did not start" >&2; exit 1; fi

shoot() { # NAME HASH
  "$browser" --headless --no-sandbox --disable-gpu --hide-scrollbars --window-size=1100,560 \
    --virtual-time-budget=60000 --screenshot="$work/$1.png" "http://$addr/#$2" >/dev/null 2>&1
  "$browser" --headless --no-sandbox --disable-gpu --virtual-time-budget=60000 \
    --dump-dom "http://$addr/#$2" 2>/dev/null >"$work/$1.html"
  if ! grep -q 'data-ready="1"' "$work/$1.html"; then
    echo "preview-test: FAILED: the preview image of #$2 never loaded" >&2
    grep -o '<p id="status">[^<]*' "$work/$1.html" >&2 || true
    exit 1
  fi
}

shoot day "elevation=35&azimuth=135&preset=earth&exposure=-3.9&layout=equirect"
shoot dusk "elevation=1&azimuth=270&preset=earth&exposure=-2.5&layout=equirect"
if cmp -s "$work/day.png" "$work/dusk.png"; then
  echo "preview-test: FAILED: a different sun elevation gave the same screenshot" >&2
  exit 1
fi
if [[ -n "$save" ]]; then cp "$work/day.png" "$save/preview.png"; fi
echo "preview-test: passed (two skies, two different screenshots, $browser)"
