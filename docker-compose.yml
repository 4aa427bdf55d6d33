# Scale-out topology: PostgreSQL as the one coordination point, API processes
# and worker processes sharing it and one media volume. No second queue system.
#
#   PLANIT_SECRET_KEY=... PLANIT_ADMIN_PASSWORD=... docker compose up --build --scale worker=3
#
# The same image runs every role; only the command differs. README "Running at scale"
# explains each service and how the shape extends across machines.

x-planit-env: &planit-env
  PLANIT_ENVIRONMENT: production
  PLANIT_DATABASE_URL: postgresql+psycopg://planit:planit@db:5432/planit
  PLANIT_MEDIA_ROOT: /data/media
  PLANIT_DATASETS_DIR: /data/datasets
  PLANIT_VAR_DIR: /data/var
  PLANIT_SECRET_KEY: ${PLANIT_SECRET_KEY:?set PLANIT_SECRET_KEY}
  PLANIT_ADMIN_PASSWORD: ${PLANIT_ADMIN_PASSWORD:?set PLANIT_ADMIN_PASSWORD}
  PLANIT_PUBLIC_BASE_URL: ${PLANIT_PUBLIC_BASE_URL:-http://localhost:8000}
  PLANIT_LOG_LEVEL: ${PLANIT_LOG_LEVEL:-INFO}

services:
  db:
    image: postgres:16
    environment:
      POSTGRES_USER: planit
      POSTGRES_PASSWORD: planit
      POSTGRES_DB: planit
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U planit -d planit"]
      interval: 2s
      timeout: 3s
      retries: 30

  migrate:
    build: .
    image: planit:latest
    command: ["planit", "db", "upgrade"]
    environment: *planit-env
    depends_on:
      db:
        condition: service_healthy
    restart: "no"

  api:
    build: .
    image: planit:latest
    command: ["planit", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "2"]
    environment: *planit-env
    ports:
      - "8000:8000"
    volumes:
      - media:/data
    depends_on:
      migrate:
        condition: service_completed_successfully
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz')"]
      interval: 5s
      timeout: 3s
      retries: 10

  worker:
    build: .
    image: planit:latest
    command: ["planit", "worker"]
    environment: *planit-env
    volumes:
      - media:/data
    depends_on:
      migrate:
        condition: service_completed_successfully
    deploy:
      replicas: 2
    stop_grace_period: 60s

volumes:
  pgdata:
  media:
