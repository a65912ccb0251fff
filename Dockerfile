# pendabsorb lab server: the dashboard for a classroom, one container.
#   docker build -t pendabsorb .
#   docker run --rm -p 5006:5006 -e PENDABSORB_ALLOW_WEBSOCKET_ORIGIN=localhost:5006 pendabsorb
# The install and start steps live in docker/*.sh so tests/serving/test_docker_steps.py runs exactly them.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PYTHONMALLOC=malloc \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    NUMBA_CACHE_DIR=/var/cache/pendabsorb/numba \
    PENDABSORB_ADDRESS=0.0.0.0 \
    PENDABSORB_PORT=5006 \
    PENDABSORB_NUM_PROCS=1 \
    PENDABSORB_MAX_SESSIONS=40

# PYTHONMALLOC=malloc: small objects from glibc malloc rather than pymalloc's arenas, which stay
# mapped while any object in them lives -- after a class leaves, the server's memory came back to
# +5 % of idle instead of +15-17 % (bench/load.py, N = 20, 2 processes)
WORKDIR /opt/pendabsorb

# dependencies first (their layer survives source edits), then the package; the dashboard it
# serves is the installed package's entry point (pendabsorb.serving.app), so app/ is not copied
COPY requirements.lock pyproject.toml README.md ./
COPY docker/ docker/
COPY src/ src/
RUN sh docker/install.sh \
    && groupadd --system --gid 10001 lab \
    && useradd --system --uid 10001 --gid 10001 --no-create-home --home-dir /nonexistent --shell /usr/sbin/nologin lab \
    && mkdir -p "$NUMBA_CACHE_DIR" \
    && chown -R 10001:10001 "$NUMBA_CACHE_DIR"

# compile every numba kernel once, as the runtime user, into the cache it will read
USER 10001:10001
RUN python docker/warm.py

EXPOSE 5006
# /readiness: 200 only when a page can be built and the kernels load (/liveness only says "process alive")
HEALTHCHECK --interval=30s --timeout=30s --start-period=30s --retries=3 \
    CMD ["python", "/opt/pendabsorb/docker/healthcheck.py"]
CMD ["sh", "/opt/pendabsorb/docker/start.sh"]
