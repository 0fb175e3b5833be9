#!/usr/bin/env bash
# Replays the build stage of the Dockerfile without a container engine: copies exactly what
# its COPY lines copy (from the repository, into a scratch folder standing for WORKDIR) and
# runs its `cargo build` command there, offline. A file the build needs that no COPY line
# copies fails here as it would fail `docker build`.
#
#   scripts/docker-build-replay.sh            # uses $CARGO_TARGET_DIR (dependencies reused)
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
dockerfile="$repo/Dockerfile"
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT

# The build stage: from its FROM line up to the next FROM; continuation lines joined.
stage="$(awk '/^FROM /{n++} n==1' "$dockerfile" | sed -e ':a' -e '/\\$/N; s/\\\n/ /; ta')"

copies=0
while read -r kw rest; do
    case "$kw" in
    COPY)
        # shellcheck disable=SC2206
        args=($rest)
        if [[ "${args[0]}" == --* ]]; then
            echo "replay: COPY with options is not replayed: $rest" >&2
            exit 1
        fi
        dest="${args[-1]}"
        unset 'args[-1]'
        for src in "${args[@]}"; do
            if [[ ! -e "$repo/$src" ]]; then
                echo "replay: COPY source $src does not exist" >&2
                exit 1
            fi
            # `COPY a b ./` puts a and b in ./; `COPY src ./src` puts src's contents in ./src.
            if [[ "$dest" == */ ]]; then
                mkdir -p "$scratch/$dest"
                cp -R "$repo/$src" "$scratch/$dest"
            else
                mkdir -p "$(dirname "$scratch/$dest")"
                cp -R "$repo/$src" "$scratch/$dest"
            fi
            copies=$((copies + 1))
        done
        ;;
    RUN)
        build="$(printf '%s\n' "$rest" | sed -e 's/&&/\n/g' | grep -m1 'cargo build' || true)"
        ;;
    esac
done <<<"$stage"

if [[ $copies -eq 0 || -z "${build:-}" ]]; then
    echo "replay: no COPY lines or no cargo build command in the build stage" >&2
    exit 1
fi
echo "replay: copied $copies paths; running: $build --offline"
cd "$scratch"
# The dependencies are the lock file's, from the local registry cache (no network).
eval "$build --offline"
echo "replay: the Dockerfile's build stage builds"
