#!/usr/bin/env bash
# Cold and warm latency of GET /v1/envmap 1024x512 (default quality: balanced) per format.
set -u
BIN="$(cd "$(dirname "$0")/.." && pwd)/target/release/skyserve"
PORT=18181
for fmt in exr hdr png; do
  $BIN serve --addr 127.0.0.1:$PORT --no-prewarm >/dev/null 2>/dev/null &
  pid=$!
  sleep 0.3
  url="http://127.0.0.1:$PORT/v1/envmap?preset=earth&sun_zenith_deg=60&sun_azimuth_deg=90&width=1024&format=$fmt"
  cold=$(curl -s -o /dev/null -D /tmp/cold.h -w '%{time_total}' "$url")
  warm=()
  for i in $(seq 1 15); do warm+=($(curl -s -o /dev/null -D /tmp/warm.h -w '%{time_total}' "$url")); done
  sorted=$(printf '%s\n' "${warm[@]}" | sort -n)
  med=$(echo "$sorted" | sed -n 8p); min=$(echo "$sorted" | head -1); max=$(echo "$sorted" | tail -1)
  h() { tr -d '\r' < $1 | awk -v k="$2" 'tolower($1) == k":" {print $2}'; }
  echo "$fmt cold=${cold}s (build $(h /tmp/cold.h x-sky-build-ms) ms, cache $(h /tmp/cold.h x-sky-cache)) warm median=${med}s min=${min}s max=${max}s (last: bake $(h /tmp/warm.h x-sky-bake-ms) ms, encode $(h /tmp/warm.h x-sky-encode-ms) ms, cache $(h /tmp/warm.h x-sky-cache)) bytes=$(h /tmp/warm.h content-length)"
  kill -TERM $pid; wait $pid
done

# The first request for a new sun on a running server (the target of a cold map): `earth`
# at the default options answers from its prewarmed full set (bake + encode), another
# preset from the scene plan of that sun (build + bake + encode). curl's time_total, the
# 6.3 MB body included.
$BIN serve --addr 127.0.0.1:$PORT >/dev/null 2>/dev/null &
pid=$!
# The prewarmed full set takes about half a second.
sleep 3
for preset in earth rayleigh-only; do
  times=()
  for z in 0 15 30 45 60 75 80 85 90 96; do
    url="http://127.0.0.1:$PORT/v1/envmap?preset=$preset&sun_zenith_deg=$z&sun_azimuth_deg=90&width=1024&format=exr"
    times+=($(curl -s -o /dev/null -w '%{time_total}' "$url"))
  done
  sorted=$(printf '%s\n' "${times[@]}" | sort -n)
  echo "$preset new suns 0-96 deg: median=$(echo "$sorted" | sed -n 5p)s min=$(echo "$sorted" | head -1)s max=$(echo "$sorted" | tail -1)s (in order: ${times[*]})"
done
kill -TERM $pid; wait $pid
