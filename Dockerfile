# HVBTA image: slim Python 3.11, non-root, with a healthcheck. One image for every service.
#   docker build -t hvbta .
#   docker run -p 8000:8000 hvbta                    (API, a plan worker and the viewer; SQLite and queue in /data)
# The viewer listens on the container's loopback unless HVBTA_VIEWER_HOST=0.0.0.0 (it has no
# authentication). docker-compose.yml runs the image as migrate, api, worker (scalable) and viewer
# on PostgreSQL and Redis; the worker service checks itself with `python -m app.jobs.healthcheck`.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    HVBTA_HOST=0.0.0.0 \
    HVBTA_PORT=8000 \
    HVBTA_DATA_DIR=/data

WORKDIR /app

# Dependencies first (cached while only the code changes).
COPY pyproject.toml README.md ./
RUN mkdir -p app && touch app/__init__.py \
    && pip install . \
    && pip uninstall -y hvbta \
    && rm -rf app

# The code, installed editable so migrations/ and static/ are found beside it.
COPY app ./app
COPY migrations ./migrations
COPY alembic.ini ./
COPY static ./static
# A C compiler only for the build of the compiled path search (app/engine/mapf/_sipp.c), then removed.
RUN apt-get update && apt-get install -y --no-install-recommends gcc libc6-dev \
    && pip install --no-deps -e . \
    && python -c "from app.engine.mapf.sipp import COMPILED; assert COMPILED, 'the compiled search was not built'" \
    && apt-get purge -y gcc libc6-dev && apt-get autoremove -y && rm -rf /var/lib/apt/lists/* \
    && groupadd --system --gid 10001 hvbta \
    && useradd --system --uid 10001 --gid hvbta --home-dir /app --shell /usr/sbin/nologin hvbta \
    && mkdir -p /data && chown hvbta:hvbta /data

USER hvbta
VOLUME ["/data"]
EXPOSE 8000 8080

HEALTHCHECK --interval=10s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-m", "app.api.healthcheck"]

CMD ["hvbta", "serve"]
