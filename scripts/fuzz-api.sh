#!/usr/bin/env bash
# Fuzzes the HTTP API against openapi.yaml with schemathesis (installed into a venv), every
# check, on a release build started on loopback. Exits non-zero on any failure.
#
#   scripts/fuzz-api.sh                 # ~10 minutes: 200 examples per operation, every phase
#   scripts/fuzz-api.sh --short         # ~2 minutes, for CI
#   MAX_EXAMPLES=50 scripts/fuzz-api.sh
#
# The built-in positive_data_acceptance check is replaced by scripts/fuzz/hooks.py's, which
# allows the refusals that only cross-field rules explain (see that file).
set -euo pipefail
cd "$(dirname "$0")/.."
short=0
[[ "${1:-}" == "--short" ]] && short=1
MAX_EXAMPLES=${MAX_EXAMPLES:-$([[ $short == 1 ]] && echo 25 || echo 200)}
MAX_TIME=${MAX_TIME:-$([[ $short == 1 ]] && echo 150 || echo 900)}
VENV=${FUZZ_VENV:-${CARGO_TARGET_DIR:-target}/fuzz-venv}
BIN="${CARGO_TARGET_DIR:-target}/release/skyserve"

if [[ ! -x "$VENV/bin/schemathesis" ]]; then
    echo "fuzz-api: installing schemathesis into $VENV" >&2
    python3 -m venv "$VENV" >&2 || { apt-get update -qq && apt-get install -y -qq python3-venv >&2 && python3 -m venv "$VENV"; }
    "$VENV/bin/pip" install -q 'schemathesis>=4.3,<5' >&2
fi
cargo build --release --bin skyserve >&2

work=$(mktemp -d)
pid=""
cleanup() { [[ -n "$pid" ]] && kill "$pid" 2>/dev/null; wait 2>/dev/null; rm -rf "$work"; }
trap cleanup EXIT
port=18690
# Small tables keep each cold build short: draft is what most fuzzed atmospheres get anyway.
"$BIN" serve --addr "127.0.0.1:$port" --no-prewarm --workers 2 --queue 64 \
    --request-timeout 30 >"$work/server.log" 2>&1 &
pid=$!
for _ in $(seq 100); do curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break; sleep 0.1; done

# One worker: CPython 3.11's AST constructor is not safe across threads (schemathesis's
# coverage phase then fails with 'AST constructor recursion depth mismatch').
export SCHEMATHESIS_HOOKS=hooks PYTHONPATH="$PWD/scripts/fuzz${PYTHONPATH:+:$PYTHONPATH}"
set +e
"$VENV/bin/schemathesis" --config-file scripts/fuzz/schemathesis.toml run openapi.yaml --url "http://127.0.0.1:$port" \
    --checks all --exclude-checks positive_data_acceptance \
    --max-examples "$MAX_EXAMPLES" --max-time "$MAX_TIME" --workers 1 \
    --request-timeout 60 --max-response-time 35 --suppress-health-check all --seed 20261215 \
    --warnings off 2>&1 | tee "$work/fuzz.log"
rc=${PIPESTATUS[0]}
set -e
if ! kill -0 "$pid" 2>/dev/null; then echo "fuzz-api: the server died" >&2; rc=1; fi
echo "fuzz-api: schemathesis exit $rc; server peak RSS $(awk '/VmHWM/{printf "%d MiB", $2/1024}' /proc/$pid/status 2>/dev/null)"
exit "$rc"
