#!/usr/bin/env bash
# Bounded load and fault runs against a release build on loopback (127.0.0.1 only), each
# printing throughput, p50/p99/max, non-2xx and peak RSS, and failing (exit 1) when a limit of
# docs/reliability.md breaks. Installs wrk (apt) if missing.
#
#   scripts/loadtest.sh            # every scenario, ~3 minutes on 2 cores
#   DURATION=5s scripts/loadtest.sh
set -uo pipefail
cd "$(dirname "$0")/.."
DURATION="${DURATION:-10s}"
BIN="${CARGO_TARGET_DIR:-target}/release/skyserve"
command -v wrk >/dev/null || { apt-get install -y wrk >/dev/null 2>&1 || { apt-get update >/dev/null && apt-get install -y wrk >/dev/null; }; }
cargo build --release --bin skyserve >/dev/null 2>&1 || { echo "build failed"; exit 1; }
FAIL=0
fail() { echo "LIMIT BROKEN: $*"; FAIL=1; }
PORT=18480
start() { # args...: starts a server on 127.0.0.1:$PORT, sets PID
    "$BIN" serve --addr "127.0.0.1:$PORT" "$@" >/dev/null 2>/tmp/skyserve-load.log &
    PID=$!
    for _ in $(seq 200); do curl -sf "http://127.0.0.1:$PORT/healthz" >/dev/null && return; sleep 0.05; done
}
stop() { kill "$PID" 2>/dev/null; wait "$PID" 2>/dev/null; }
rss_mib() { awk '/VmHWM/{printf "%d", $2/1024}' "/proc/$PID/status"; }
metric() { curl -s "http://127.0.0.1:$PORT/metrics" | awk -v n="$1" '$1==n{print $2}'; }
wait_ready() { for _ in $(seq 1200); do [ "$(metric skyserve_lut_cache_entries)" = "1" ] && return; sleep 0.1; done; }
# wrk's summary as: rps p50 p99 max non2xx
run_wrk() { # connections script url
    local out; out=$(wrk -t2 -c"$1" -d"$DURATION" --latency -s "$2" "$3" 2>&1)
    local rps p50 p99 max non
    rps=$(awk '/Requests\/sec/{print $2}' <<<"$out")
    p50=$(awk '$1=="50%"{print $2}' <<<"$out")
    p99=$(awk '$1=="99%"{print $2}' <<<"$out")
    max=$(awk '$1=="Latency"{print $4}' <<<"$out")
    non=$(awk '/Non-2xx/{print $5}' <<<"$out"); non=${non:-0}
    echo "$rps $p50 $p99 $max $non"
}
ms() { # wrk duration (1.2ms, 3.4s, 500us) -> ms
    awk -v v="$1" 'BEGIN{ if (v ~ /us$/) print v/1000; else if (v ~ /ms$/) print v+0; else if (v ~ /m$/) print v*60000; else print v*1000 }'
}
report() { # name rps p50 p99 max non rss
    printf '%-34s %9s req/s  p50 %8s  p99 %8s  max %8s  non-2xx %6s  peak RSS %5s MiB\n' "$@"
}
LUA=$(mktemp -d); trap 'rm -rf "$LUA"; stop' EXIT
cat > "$LUA/map.lua" <<'L'
wrk.path = "/v1/envmap?preset=earth&sun_zenith_deg=60&sun_azimuth_deg=90&width=512&format=hdr"
L
cat > "$LUA/suns.lua" <<'L'
local i = 0
request = function()
  i = i + 1
  local z = (i % 200) * 0.45
  return wrk.format("GET", "/v1/envmap?preset=earth&sun_zenith_deg=" .. z .. "&width=64&format=hdr")
end
L
cat > "$LUA/flood.lua" <<'L'
local i = 0
wrk.method = "POST"
wrk.headers["Content-Type"] = "application/json"
request = function()
  i = i + 1
  local a = 0.05 + (i % 100000) * 1e-6
  local body = '{"atmosphere": {"preset": "earth"}, "quality": "draft", "sun": {"zenith_deg": 40}, "views": [{"zenith_deg": 10}], "observer": {"altitude_m": ' .. (i % 100000) .. '}}'
  return wrk.format(nil, "/v1/radiance", nil, body)
end
L

echo "== warm radiance (prewarmed earth, 16 views)"
start
wait_ready
for c in 8 64 256; do
    read -r rps p50 p99 max non <<<"$(run_wrk "$c" scripts/radiance.lua "http://127.0.0.1:$PORT/v1/radiance")"
    report "radiance c=$c" "$rps" "$p50" "$p99" "$max" "$non" "$(rss_mib)"
    [ "$non" = 0 ] || fail "radiance c=$c: $non non-2xx"
    if [ "$c" = 64 ]; then
        awk -v r="$rps" 'BEGIN{exit !(r>=20000)}' || fail "radiance c=64: $rps req/s < 20000"
        awk -v p="$(ms "$p99")" 'BEGIN{exit !(p<=20)}' || fail "radiance c=64: p99 $p99 > 20 ms"
    fi
    if [ "$c" = 256 ]; then
        awk -v p="$(ms "$p99")" 'BEGIN{exit !(p<=50)}' || fail "radiance c=256: p99 $p99 > 50 ms"
    fi
done
echo "== warm 512x256 hdr maps"
read -r rps p50 p99 max non <<<"$(run_wrk 16 "$LUA/map.lua" "http://127.0.0.1:$PORT")"
report "map 512 hdr c=16" "$rps" "$p50" "$p99" "$max" "$non" "$(rss_mib)"
[ "$non" = 0 ] || fail "maps: $non non-2xx"
awk -v r="$rps" 'BEGIN{exit !(r>=1000)}' || fail "maps: $rps req/s < 1000"
echo "== 200 distinct suns (64 wide hdr)"
b0=$(metric skyserve_lut_builds_total)
read -r rps p50 p99 max non <<<"$(run_wrk 16 "$LUA/suns.lua" "http://127.0.0.1:$PORT")"
report "200 suns c=16" "$rps" "$p50" "$p99" "$max" "$non" "$(rss_mib)"
[ "$non" = 0 ] || fail "suns: $non non-2xx"
[ "$(metric skyserve_lut_builds_total)" = "$b0" ] || fail "suns: builds went from $b0 to $(metric skyserve_lut_builds_total)"
stop

echo "== cold herd (64 clients, one new atmosphere)"
start --no-prewarm
python3 scripts/faults.py herd "127.0.0.1:$PORT" 64 || fail "cold herd"
b=$(metric skyserve_lut_builds_total); [ "$b" = 1 ] || fail "cold herd: $b builds"
echo "cold herd: builds $b, peak RSS $(rss_mib) MiB"
stop

echo "== flood of distinct atmospheres (draft scenes), /healthz probed"
CACHE=64; IMG=64
start --no-prewarm --cache-bytes ${CACHE}MiB --image-cache-bytes ${IMG}MiB --queue 16
python3 scripts/faults.py probe "127.0.0.1:$PORT" 10 > "$LUA/probe" &
PROBE=$!
read -r rps p50 p99 max non <<<"$(run_wrk 64 "$LUA/flood.lua" "http://127.0.0.1:$PORT")"
wait $PROBE; cat "$LUA/probe"
report "flood c=64" "$rps" "$p50" "$p99" "$max" "$non" "$(rss_mib)"
grep -q "^ok" "$LUA/probe" || fail "flood: /healthz $(cat "$LUA/probe")"
[ "$(rss_mib)" -le $((CACHE + IMG + 256)) ] || fail "flood: peak RSS $(rss_mib) MiB > $((CACHE + IMG + 256))"
stop

echo "== slowloris, idle connections (ulimit -n 256), slow readers"
( ulimit -n 256; exec "$BIN" serve --addr "127.0.0.1:$PORT" --header-read-timeout 2s --idle-timeout 5s --image-cache-bytes ${IMG}MiB --cache-bytes 512MiB >/dev/null 2>>/tmp/skyserve-load.log ) &
PID=$!
for _ in $(seq 200); do curl -sf "http://127.0.0.1:$PORT/healthz" >/dev/null && break; sleep 0.05; done
wait_ready
python3 scripts/faults.py slowloris "127.0.0.1:$PORT" 300 || fail "slowloris"
python3 scripts/faults.py idle "127.0.0.1:$PORT" 300 || fail "idle connections"
python3 scripts/faults.py slowreaders "127.0.0.1:$PORT" 30 || fail "slow readers"
r=$(rss_mib); echo "slow readers: peak RSS $r MiB (bound $((512 + IMG + 256)))"
[ "$r" -le $((512 + IMG + 256)) ] || fail "slow readers: peak RSS $r MiB"
stop
echo "== slow readers of distinct maps (--flight-bytes ${IMG}MiB)"
start --no-prewarm --image-cache-bytes ${IMG}MiB --flight-bytes ${IMG}MiB --cache-bytes ${CACHE}MiB
python3 scripts/faults.py distinctreaders "127.0.0.1:$PORT" 30 || fail "distinct slow readers"
r=$(rss_mib); echo "distinct slow readers: peak RSS $r MiB (bound $((CACHE + IMG + IMG + 256)))"
[ "$r" -le $((CACHE + IMG + IMG + 256)) ] || fail "distinct slow readers: peak RSS $r MiB"
stop
[ $FAIL = 0 ] && echo "ALL LIMITS HELD" || echo "SOME LIMITS BROKEN"
exit $FAIL
