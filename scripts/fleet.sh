#!/usr/bin/env bash
# A fleet on this machine: redis-server, three skyserve replicas sharing it (--store), and
# nginx in front as a round-robin load balancer, everything on 127.0.0.1. Checks, exiting
# non-zero on the first that fails:
#
#   1. a cold herd (200 concurrent POST /v1/luts for one new atmosphere through nginx) makes
#      exactly one build across the three replicas (sum of skyserve_lut_builds_total), where
#      three replicas without the store make three;
#   2. a replica killed in the middle of a build leaves the others to finish it once its lease
#      has expired;
#   3. Redis stopped in the middle of a herd costs no failed request;
#   4. a stored set overwritten in Redis is refused, counted and rebuilt;
#
# and prints the figures: cold-herd latency with and without the store, a warm set's load
# from Redis against its build. `--short` (CI, about a minute): draft sets, 100-request herds
# for checks 2-4. Without it: balanced sets for the figures.
#
# Usage: scripts/fleet.sh [--short]   (builds the release binary; honours CARGO_TARGET_DIR)
set -euo pipefail

SHORT=0
[[ "${1:-}" == "--short" ]] && SHORT=1
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
QUALITY=balanced
HERD=200
SMALL_HERD=200
if [[ $SHORT == 1 ]]; then
  QUALITY=draft
  SMALL_HERD=100
fi
LEASE=3s # short, so that check 2 does not wait long for the dead replica's lease

need() { command -v "$1" >/dev/null 2>&1; }
missing=()
need redis-server || missing+=(redis-server)
need redis-cli || missing+=(redis-tools)
need nginx || missing+=(nginx)
need curl || missing+=(curl)
need python3 || missing+=(python3)
if ((${#missing[@]})); then
  echo "fleet: installing ${missing[*]}"
  apt-get update -qq >/dev/null
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
fi
NGINX="$(command -v nginx || echo /usr/sbin/nginx)"

(cd "$ROOT" && cargo build --release --quiet)
BIN="${CARGO_TARGET_DIR:-$ROOT/target}/release/skyserve"
[[ "$BIN" = /* ]] || BIN="$ROOT/$BIN"

WORK="$(mktemp -d /tmp/skyserve-fleet.XXXXXX)"
# Ports from this process's id, so two runs on one machine do not meet.
BASE=$((20000 + ($$ % 2000) * 10))
REDIS_PORT=$BASE
LB_PORT=$((BASE + 1))
PORTS=($((BASE + 2)) $((BASE + 3)) $((BASE + 4)))
PIDS=("" "" "")
REDIS_PID=""

cleanup() {
  for pid in "${PIDS[@]}" $REDIS_PID; do
    [[ -n "$pid" ]] && kill "$pid" 2>/dev/null || true
  done
  [[ -f "$WORK/nginx.pid" ]] && kill "$(cat "$WORK/nginx.pid")" 2>/dev/null || true
  sleep 0.2
  rm -rf "$WORK"
}
trap cleanup EXIT

fail() {
  echo "fleet: FAILED: $*" >&2
  for i in 0 1 2; do [[ -f "$WORK/r$i.log" ]] && tail -5 "$WORK/r$i.log" >&2; done
  exit 1
}

start_redis() {
  redis-server --bind 127.0.0.1 --port "$REDIS_PORT" --save '' --appendonly no \
    --maxmemory 512mb --maxmemory-policy allkeys-lru --logfile "$WORK/redis.log" &
  REDIS_PID=$!
  for _ in $(seq 50); do redis-cli -p "$REDIS_PORT" ping >/dev/null 2>&1 && return; sleep 0.1; done
  fail "redis-server did not start"
}
stop_redis() {
  redis-cli -p "$REDIS_PORT" shutdown nosave >/dev/null 2>&1 || true
  wait "$REDIS_PID" 2>/dev/null || true
  REDIS_PID=""
}
rcli() { redis-cli -p "$REDIS_PORT" "$@"; }

# start_replica I [extra args]: replica I on its port, waits for /healthz.
start_replica() {
  local i=$1
  shift
  "$BIN" serve --addr "127.0.0.1:${PORTS[$i]}" --no-prewarm --workers 2 "$@" \
    >"$WORK/r$i.out" 2>>"$WORK/r$i.log" &
  PIDS[$i]=$!
  for _ in $(seq 100); do
    curl -sf "http://127.0.0.1:${PORTS[$i]}/healthz" >/dev/null 2>&1 && return
    sleep 0.05
  done
  fail "replica $i did not start"
}
stop_replica() {
  local i=$1
  [[ -n "${PIDS[$i]}" ]] || return 0
  kill "${PIDS[$i]}" 2>/dev/null || true
  wait "${PIDS[$i]}" 2>/dev/null || true
  PIDS[$i]=""
}
fleet() { # fleet [extra args]: three replicas
  for i in 0 1 2; do start_replica "$i" "$@"; done
}
stop_fleet() { for i in 0 1 2; do stop_replica "$i"; done; }
STORE=(--store "redis://127.0.0.1:$REDIS_PORT" --store-lease "$LEASE")

metric() { # metric PORT NAME: the sample's value (0 when absent)
  curl -s "http://127.0.0.1:$1/metrics" | awk -v n="$2" '$1 == n {v = $2} END {print v + 0}'
}
sum_metric() {
  local total=0
  for i in 0 1 2; do
    [[ -n "${PIDS[$i]}" ]] || continue
    total=$(python3 -c "print($total + $(metric "${PORTS[$i]}" "$1"))")
  done
  echo "$total"
}
builds() { sum_metric skyserve_lut_builds_total | cut -d. -f1; }

# nginx: round robin over the three replicas, loopback only, retrying the next replica when
# one refuses the connection (a killed replica).
cat >"$WORK/nginx.conf" <<EOF
worker_processes 1;
pid $WORK/nginx.pid;
error_log $WORK/nginx-error.log warn;
daemon on;
events { worker_connections 1024; }
http {
  access_log off;
  client_body_temp_path $WORK/nginx-body;
  proxy_temp_path $WORK/nginx-proxy;
  fastcgi_temp_path $WORK/nginx-fastcgi;
  uwsgi_temp_path $WORK/nginx-uwsgi;
  scgi_temp_path $WORK/nginx-scgi;
  upstream skyserve {
    server 127.0.0.1:${PORTS[0]} max_fails=0;
    server 127.0.0.1:${PORTS[1]} max_fails=0;
    server 127.0.0.1:${PORTS[2]} max_fails=0;
    keepalive 32;
  }
  server {
    listen 127.0.0.1:$LB_PORT;
    location / {
      proxy_pass http://skyserve;
      proxy_http_version 1.1;
      proxy_set_header Connection "";
      proxy_read_timeout 120s;
      proxy_next_upstream error timeout;
    }
  }
}
EOF
"$NGINX" -c "$WORK/nginx.conf" -p "$WORK" 2>"$WORK/nginx-start.log" || fail "nginx: $(cat "$WORK/nginx-start.log")"
LB="http://127.0.0.1:$LB_PORT"

# A new atmosphere for each step: the earth preset with a ground albedo no other step uses.
start_redis
start_replica 0
curl -s "http://127.0.0.1:${PORTS[0]}/v1/presets" >"$WORK/presets.json"
stop_replica 0
body() { # body ALBEDO [QUALITY]: a /v1/luts request for earth with that ground albedo
  python3 - "$WORK/presets.json" "$1" "${2:-$QUALITY}" <<'PY'
import json, sys
presets = json.load(open(sys.argv[1]))["presets"]
a = next(p["atmosphere"] for p in presets if p["name"] == "earth")
a["ground_albedo"] = [float(sys.argv[2])] * len(a["wavelengths_nm"])
print(json.dumps({"atmosphere": a, "quality": sys.argv[3]}))
PY
}

# herd N BODYFILE URL OUT: N concurrent POSTs; OUT gets "status seconds" per request.
herd() {
  seq "$1" | xargs -P "$1" -I{} curl -s -o /dev/null -m 120 -w '%{http_code} %{time_total}\n' \
    -X POST -H 'Content-Type: application/json' --data-binary "@$2" "$3/v1/luts" >"$4" || true
}
# stats OUT: "ok/total, median and slowest seconds"
stats() {
  python3 - "$1" <<'PY'
import sys
rows = [l.split() for l in open(sys.argv[1]) if l.strip()]
ok = sorted(float(t) for c, t in rows if c == "200")
med = ok[len(ok) // 2] if ok else float("nan")
print(f"{len(ok)}/{len(rows)} ok, median {med:.2f} s, slowest {max(ok, default=float('nan')):.2f} s")
PY
}
all_ok() { [[ $(awk '$1 != "200"' "$1" | wc -l) == 0 && $(wc -l <"$1") -gt 0 ]]; }

echo "fleet: redis 127.0.0.1:$REDIS_PORT, nginx $LB -> replicas ${PORTS[*]}, $QUALITY sets"

# 1. The cold herd, without the store and then with it.
body 0.11 >"$WORK/herd.json"
fleet
herd "$HERD" "$WORK/herd.json" "$LB" "$WORK/nostore.txt"
all_ok "$WORK/nostore.txt" || fail "herd without the store: $(stats "$WORK/nostore.txt")"
nostore_builds=$(builds)
nostore_build_s=$(python3 -c "print(round($(sum_metric skyserve_lut_build_seconds_sum) / max($nostore_builds, 1), 2))")
stop_fleet
fleet "${STORE[@]}"
herd "$HERD" "$WORK/herd.json" "$LB" "$WORK/store.txt"
all_ok "$WORK/store.txt" || fail "herd with the store: $(stats "$WORK/store.txt")"
store_builds=$(builds)
echo "1. cold herd of $HERD, no store:   $nostore_builds builds, $(stats "$WORK/nostore.txt")"
echo "   cold herd of $HERD, with store: $store_builds build,  $(stats "$WORK/store.txt")"
[[ "$store_builds" == 1 ]] || fail "the herd made $store_builds builds with the store, not 1"

# The warm set: a fresh replica loads it from Redis instead of building.
sleep 0.5 # the builder writes the set after answering
stop_replica 0
start_replica 0 "${STORE[@]}"
load_s=$(curl -s -o /dev/null -w '%{time_total}' -X POST -H 'Content-Type: application/json' \
  --data-binary "@$WORK/herd.json" "http://127.0.0.1:${PORTS[0]}/v1/luts")
[[ $(metric "${PORTS[0]}" skyserve_lut_builds_total) == 0 ]] || fail "the warm set was built, not loaded"
decode_s=$(python3 -c "print(round($(metric "${PORTS[0]}" skyserve_store_load_seconds_sum), 3))")
blob=$(rcli --scan --pattern 'skyserve:*:lut:*' | head -1)
echo "   warm set from Redis: ${load_s} s for the request (fetch+check+decode ${decode_s} s," \
  "$(rcli strlen "$blob") bytes) against a build of ${nostore_build_s} s"

# 2. A replica killed in the middle of a build: the others finish it within the lease. A
# balanced set, so that the build is still running when the replica dies.
body 0.12 balanced >"$WORK/kill.json"
curl -s -o /dev/null -X POST -H 'Content-Type: application/json' --data-binary "@$WORK/kill.json" \
  "http://127.0.0.1:${PORTS[0]}/v1/luts" &
for _ in $(seq 100); do
  [[ -n "$(rcli --scan --pattern 'skyserve:*:lease:*')" ]] && break
  sleep 0.05
done
[[ -n "$(rcli --scan --pattern 'skyserve:*:lease:*')" ]] || fail "replica 0 took no lease"
before=$(builds)
t0=$(date +%s.%N)
herds=()
for i in 1 2; do
  herd $((SMALL_HERD / 2)) "$WORK/kill.json" "http://127.0.0.1:${PORTS[$i]}" "$WORK/kill$i.txt" &
  herds+=($!)
done
sleep 0.2
[[ -n "$(rcli --scan --pattern 'skyserve:*:lease:*')" ]] || fail "replica 0 finished before it could be killed"
kill -9 "${PIDS[0]}"
wait "${PIDS[0]}" 2>/dev/null || true
PIDS[0]=""
for j in "${herds[@]}"; do wait "$j" || true; done
t1=$(date +%s.%N)
cat "$WORK/kill1.txt" "$WORK/kill2.txt" >"$WORK/kill.txt"
all_ok "$WORK/kill.txt" || fail "after the kill: $(stats "$WORK/kill.txt")"
after=$(builds)
echo "2. replica 0 killed mid-build (lease $LEASE): replicas 1, 2 made $((after - before)) build," \
  "$(stats "$WORK/kill.txt"); all answered $(python3 -c "print(round($t1 - $t0, 2))") s after the herd began"
[[ $((after - before)) == 1 ]] || fail "replicas 1 and 2 made $((after - before)) builds, not 1"
start_replica 0 "${STORE[@]}"

# 3. Redis stopped in the middle of a herd: no request fails.
body 0.13 >"$WORK/down.json"
herd "$SMALL_HERD" "$WORK/down.json" "$LB" "$WORK/down.txt" &
herd_pid=$!
sleep 0.2
stop_redis
wait "$herd_pid" || true
body 0.14 >"$WORK/down2.json"
herd 20 "$WORK/down2.json" "$LB" "$WORK/down2.txt"
cat "$WORK/down2.txt" >>"$WORK/down.txt"
all_ok "$WORK/down.txt" || fail "with Redis stopped: $(stats "$WORK/down.txt")"
echo "3. Redis stopped mid-herd: $(stats "$WORK/down.txt"), store errors counted:" \
  "$(sum_metric skyserve_store_errors_total)"
start_redis

# 4. A corrupted stored set: refused, counted, rebuilt.
body 0.15 >"$WORK/bad.json"
curl -sf -o /dev/null -X POST -H 'Content-Type: application/json' --data-binary "@$WORK/bad.json" \
  "http://127.0.0.1:${PORTS[0]}/v1/luts" || fail "building the set to corrupt"
for _ in $(seq 100); do
  key=$(rcli --scan --pattern 'skyserve:*:lut:*' | head -1)
  [[ -n "$key" ]] && break
  sleep 0.05
done
[[ -n "${key:-}" ]] || fail "the set was not stored"
len=$(rcli strlen "$key")
rcli setrange "$key" $((len / 2)) "corrupted by scripts/fleet.sh" >/dev/null
before=$(metric "${PORTS[1]}" skyserve_lut_builds_total)
code=$(curl -s -o /dev/null -w '%{http_code}' -X POST -H 'Content-Type: application/json' \
  --data-binary "@$WORK/bad.json" "http://127.0.0.1:${PORTS[1]}/v1/luts")
corrupt=$(metric "${PORTS[1]}" skyserve_store_corrupt_total)
rebuilt=$(($(metric "${PORTS[1]}" skyserve_lut_builds_total) - before))
echo "4. corrupted stored set: answer $code, corrupt sets counted $corrupt, rebuilt $rebuilt"
[[ "$code" == 200 && "$corrupt" == 1 && "$rebuilt" == 1 ]] || fail "the corrupted set was not refused and rebuilt"

echo "fleet: all checks passed"
