# skyserve: multi-stage build, release binary on a slim Debian runtime.
#
#   docker build -t skyserve .
#   docker run --rm -p 8080:8080 skyserve
#
# The builder is pinned to the same Debian release as the runtime (bookworm) so the binary's
# glibc matches. Only the manifest and the sources are copied: the data tables the core needs
# are embedded in the binary (src/data), so the runtime image holds the binary alone.

FROM rust:1-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src ./src
RUN cargo build --release --locked --bin skyserve \
 && strip target/release/skyserve

FROM debian:bookworm-slim
RUN useradd --system --no-create-home --uid 10001 skyserve
COPY --from=build /src/target/release/skyserve /usr/local/bin/skyserve
USER skyserve
EXPOSE 8080
# Logs go to stderr (RUST_LOG sets the level); SIGTERM (docker stop) drains in-flight requests.
ENV RUST_LOG=info
CMD ["skyserve", "serve", "--addr", "0.0.0.0:8080"]
