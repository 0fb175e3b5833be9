# skyserve: multi-stage build, release binary on a slim Debian runtime.
#
#   docker build -t skyserve .
#   docker run --rm -p 8080:8080 skyserve
#
# The builder is pinned to the same Debian release as the runtime (bookworm) so the binary's
# glibc matches. What the build reads is copied, and only that: the manifest and lock file,
# build.rs (the commit it records is `unknown` here: .git is not copied), the sources,
# benches/ (the manifest names benches/hot_paths.rs, and cargo refuses a manifest whose
# targets are missing) and examples/ (the three.js example page is compiled into the binary).
# The data tables the core needs are embedded in the binary (src/data), so the runtime image
# holds the binary alone. `.ci/run` replays the COPY and RUN lines of
# this stage without an engine (scripts/docker-build-replay.sh), so a file the build needs
# and the COPY lines miss fails CI.

FROM rust:1-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock build.rs ./
COPY src ./src
COPY benches ./benches
COPY examples ./examples
RUN cargo build --release --locked --bin skyserve \
 && strip target/release/skyserve

FROM debian:bookworm-slim
RUN useradd --system --no-create-home --uid 10001 skyserve
COPY --from=build /src/target/release/skyserve /usr/local/bin/skyserve
USER skyserve
EXPOSE 8080
# Logs go to stderr (RUST_LOG sets the level); SIGTERM (docker stop) drains in-flight requests
# for at most --shutdown-grace (25 s by default, inside Kubernetes' 30 s), then exits.
ENV RUST_LOG=info
CMD ["skyserve", "serve", "--addr", "0.0.0.0:8080"]
