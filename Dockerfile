# One image for every PRISM service (api, trainer, worker, migrate); the command picks the role.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 MUJOCO_GL=disable PRISM_DATA_DIR=/data
RUN useradd --create-home --uid 1000 prism && mkdir -p /data && chown prism /data
WORKDIR /app

# dependencies first, so editing code does not reinstall them; the CPU index keeps torch small
COPY pyproject.toml README.md ./
COPY prism_core ./prism_core
COPY services ./services
COPY migrations ./migrations
COPY alembic.ini ./
RUN pip install --no-cache-dir --extra-index-url https://download.pytorch.org/whl/cpu .

USER prism
EXPOSE 8000
CMD ["prism", "--help"]
