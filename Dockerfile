# CrowdDrone server on Debian bookworm: a thin layer over scripts/setup (which
# CI exercises on every run), a release build, and `crowddrone serve`.
#   docker build -t crowddrone .
#   docker run -p 8080:8080 -v crowddrone-data:/data crowddrone
FROM debian:bookworm
WORKDIR /opt/crowddrone
COPY . .
RUN CROWDDRONE_RUNTIME_ONLY=1 scripts/setup \
    && cmake --preset release -DCROWDDRONE_BUILD_TESTS=OFF -DCROWDDRONE_BUILD_BENCHMARKS=OFF \
    && cmake --build --preset release --target crowddrone \
    && mkdir -p /data
EXPOSE 8080
VOLUME /data
CMD ["build/release/server/crowddrone", "serve", "--config-dir", "/opt/crowddrone/config", \
     "--bind", "0.0.0.0", "--port", "8080", "--db", "/data/crowddrone.db"]
