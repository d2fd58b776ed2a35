# hcrmp-data in a container: the README's main job, offline, results on a mounted volume.
#
#   docker build -t hcrmp-data .
#   docker run --rm -v "$PWD/results:/results" hcrmp-data
#   docker run --rm -v "$PWD/results:/results" hcrmp-data hcrmp-data drive --episodes 10
#   docker run --rm -v "$PWD/results:/results" hcrmp-data hcrmp-data verify /results
#
# torch comes from the CPU wheel index (about 200 MB, not a multi-GB CUDA build), pinned by
# constraints.txt like everything else, so the image installs the same versions as `make`.
FROM python:3.11-slim-bookworm

# libsumo's shared library links X11 and OpenGL client libraries (no display is ever opened). gcc builds
# the env's C kernels (hcrmp_data/sim/_native.c; without it the install falls back to the slower Python ones).
# Debian package versions are left to the bookworm release: pinning them breaks on every point release.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends libgl1 libx11-6 libxext6 libxrender1 libexpat1 gcc libc6-dev \
    && rm -rf /var/lib/apt/lists/*

ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1

WORKDIR /opt/hcrmp

# Dependencies first (this layer is reused while only the code changes). torch alone from the CPU wheel
# index: its 2.13.0+cpu satisfies constraints.txt's torch==2.13.0, so the second install keeps it. The rest
# are pyproject's own dependency list (read, not copied here, so the two cannot drift), pinned by constraints.txt.
COPY constraints.txt pyproject.toml ./
RUN pip install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0 \
    && python -c "import tomllib; print('\\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" \
        > /tmp/requirements.txt \
    && pip install -c constraints.txt -r /tmp/requirements.txt

# The package, its knowledge-base corpus and the pipeline profiles (a profile's paths are relative to this folder).
COPY README.md ./
COPY hcrmp_data ./hcrmp_data
COPY kb ./kb
COPY pipelines ./pipelines
COPY checkpoints ./checkpoints
RUN pip install -c constraints.txt --no-deps . \
    && pip check \
    && python -I -c "from hcrmp_data.sim import native; assert native.kernels() == 'c', 'C kernels not built'"

RUN useradd --create-home --uid 1000 --user-group hcrmp \
    && mkdir -p /results \
    && chown hcrmp:hcrmp /results

ENV HCRMP_HOME=/results \
    HF_HUB_OFFLINE=1 \
    TRANSFORMERS_OFFLINE=1 \
    MPLBACKEND=Agg \
    OMP_NUM_THREADS=1 \
    MKL_NUM_THREADS=1 \
    OPENBLAS_NUM_THREADS=1

VOLUME ["/results"]
USER 1000:1000

# The README's main job (Makefile target `repro`); tests/docker checks the two agree.
CMD ["hcrmp-data", "repro", "--profile", "smoke"]
