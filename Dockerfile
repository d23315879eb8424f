# navfilter shipboard service image: the wheel in a slim runtime (no checkout, no tests, no test extras).
#   build:  docker build -t navfilter .
#   run:    docker run -d --name navfilter --network host \
#             -v /etc/navfilter:/etc/navfilter:ro navfilter
#   check:  docker inspect --format '{{.State.Health.Status}}' navfilter
# /etc/navfilter holds navfilter.toml, the daemon's zenoh config it references (zenoh.json5) and
# zenoh-client.json5 for the health check; the image starts with copies of the bundled defaults there.
# Ports, the bridge and the NMEA output: docs/install.md.

ARG PYTHON_IMAGE=python:3.11.11-slim-bookworm

FROM ${PYTHON_IMAGE} AS builder
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN pip install "build>=1.2,<2"
WORKDIR /src
COPY pyproject.toml README.md LICENSE ./
COPY config ./config
# the demo trial; navfilter/_data/ links to it and to config/
COPY replay/zeefakkel-zigzag10.mcap replay/zeefakkel-zigzag10.nmea ./replay/
COPY navfilter ./navfilter
RUN python -m build --wheel --outdir /dist

FROM ${PYTHON_IMAGE}
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    NUMBA_CACHE_DIR=/home/navfilter/.cache/numba MPLBACKEND=Agg
RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin navfilter
COPY --from=builder /dist/ /tmp/dist/
RUN pip install /tmp/dist/navfilter-*.whl && rm -r /tmp/dist \
    && mkdir -p /etc/navfilter \
    && python -c "import shutil; from navfilter import resources as r; \
[shutil.copy(r.config_file(n), '/etc/navfilter/') for n in (r.DAEMON_CONFIG, r.ROUTER_CONFIG, r.CLIENT_CONFIG)]" \
    && navfilter --help > /dev/null

USER navfilter
# the filter's numba kernels compiled into the user's cache now, not at the daemon's first start
RUN python -c "from navfilter.config import load_ship, load_sensor_suite; \
from navfilter.core.filter.navigator import warm_up; warm_up(load_ship('zeefakkel'), load_sensor_suite('full'))"
WORKDIR /home/navfilter
VOLUME ["/etc/navfilter"]
# zenoh router of the daemon (zenoh.json5 listen endpoint; tcp/127.0.0.1 by default: use --network host)
EXPOSE 7447/tcp
# Docker's health contract is exit 0 (healthy) or 1 (unhealthy); 2 is reserved, so any failure maps to 1.
HEALTHCHECK --interval=30s --timeout=15s --start-period=30s --retries=3 \
    CMD ["sh", "-c", "navfilter healthcheck --zenoh /etc/navfilter/zenoh-client.json5 --timeout 10 || exit 1"]
ENTRYPOINT ["navfilter"]
CMD ["run", "--config", "/etc/navfilter/navfilter.toml"]
