# Wingbox console: API on 8000, 3D viewer on 8080, results in the /data volume.
#   docker build -t wingbox .
#   docker run --rm -p 8000:8000 -p 8080:8080 -v wingbox-data:/data wingbox
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    WINGBOX_HOST=0.0.0.0 \
    WINGBOX_PORT=8000 \
    WINGBOX_VIEWER_PORT=8080 \
    WINGBOX_DATA_DIR=/data

RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin wingbox \
    && mkdir -p /data && chown wingbox:wingbox /data

WORKDIR /opt/wingbox
COPY pyproject.toml README.md ./
COPY sim ./sim
COPY app ./app
COPY static ./static
RUN python -m pip install .

USER wingbox
VOLUME ["/data"]
EXPOSE 8000 8080
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:' + os.environ.get('WINGBOX_PORT', '8000') + '/healthz', timeout=2)"]
CMD ["wingbox", "serve", "--host", "0.0.0.0"]
