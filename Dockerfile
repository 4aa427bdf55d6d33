FROM python:3.12-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
WORKDIR /srv/planit

COPY pyproject.toml README.md ./
COPY planit ./planit
COPY app ./app
COPY worker ./worker
COPY migrations ./migrations
COPY static ./static
COPY templates ./templates
RUN pip install . && useradd --system --home /srv/planit planit && mkdir -p /data && chown planit /data

USER planit
EXPOSE 8000
CMD ["planit", "serve", "--host", "0.0.0.0"]
