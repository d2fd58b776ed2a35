# hcrmp-data in a container: the README's main job, offline, results on a mounted volume.
#
#   docker build -t hcrmp-data .
#   docker run --rm -v "$PWD/results:/results" hcrmp-data
#   docker run --rm -v "$PWD/results:/results" hcrmp-data hcrmp-data drive --episodes 10
#   docker run --rm -v "$PWD/results:/results" hcrmp-data hcrmp-data verify /results
#
# `make docker-check` (.ci/docker-check) builds it, runs the default command and verifies the results.
#
# Two stages: `build` compiles the env's C kernels and installs everything into the venv /opt/venv; the final
# stage gets that venv and the few runtime libraries, so gcc, headers and pip's work files stay behind.
# torch comes from the CPU wheel index (about 200 MB, not a multi-GB CUDA build), pinned by constraints.txt
# like everything else, so the image installs the same versions as `make`.
FROM python:3.11-slim-bookworm AS build

SHELL ["/bin/bash", "-o", "pipefail", "-c"]

# gcc builds the env's C kernels (hcrmp_data/sim/_native.c). libgl1 is here only to hand its two libraries
# to the final stage (below). Debian package versions are left to the bookworm release: pinning them breaks
# on every point release.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends gcc libc6-dev libgl1 \
    && rm -rf /var/lib/apt/lists/* \
    && mkdir /opt/gl \
    && cp -L "$(dpkg -L libgl1 | grep '/libGL\.so\.1$')" "$(dpkg -L libglx0 | grep '/libGLX\.so\.0$')" /opt/gl/

ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PATH=/opt/venv/bin:$PATH
RUN python -m venv /opt/venv

WORKDIR /opt/hcrmp

# Dependencies first (this layer is reused while only the code changes). torch alone, the +cpu build, from
# TORCH_INDEX_URL (another index, or a wheel folder in pip's configuration, where the CPU index is out of reach);
# it satisfies constraints.txt's torch==2.13.0, so the second install keeps it. The rest are pyproject's own
# dependency list (read, not copied here, so the two cannot drift), pinned by constraints.txt; no extras.
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
COPY constraints.txt pyproject.toml ./
RUN pip install --index-url "$TORCH_INDEX_URL" torch==2.13.0+cpu \
    && python -c "import tomllib; print(*tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies'], sep='\\n')" \
        > /tmp/requirements.txt \
    && pip install -c constraints.txt -r /tmp/requirements.txt

# Never loaded by the main job (about 500 MB): the packages' own test suites; torch's C++ tests, test programs and
# headers, and pyarrow's headers (for building extensions); SUMO's translation sources (gettext .po, compiled into
# the locale files that stay); the symbol tables of the shared libraries (their dynamic symbols stay, only native
# stack traces lose names). The libraries auditwheel vendored into `*.libs` folders keep theirs: patchelf rewrote
# them, and strip breaks such files ("ELF load command address/offset not page-aligned" on import).
# torch_shm_manager stays: `import torch` looks for it.
RUN site="$(python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')" \
    && find "$site" -type d -name tests -prune -exec rm -r {} + \
    && rm -r "$site/torch/test" "$site/torch/include" "$site/pyarrow/include" "$site/sumo_data/data/po" \
    && find "$site/torch/bin" -type f ! -name torch_shm_manager -delete \
    && find "$site" -type f -name '*.so*' ! -path '*.libs/*' -exec strip --strip-unneeded {} +

COPY README.md ./
COPY hcrmp_data ./hcrmp_data
RUN pip install -c constraints.txt --no-deps . \
    && pip check

# The C kernels must have compiled: the install skips them silently when it cannot, and the image would run
# the slower Python kernels. -I: the installed package, not the source folder in the working directory. Exit 3
# means the kernels are missing; any other failure is an import error, printed above.
RUN python -I -c "from hcrmp_data.sim import native; raise SystemExit(0 if native.kernels() == 'c' else 3)" || { \
        status=$?; \
        include="$(python -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"; \
        if [ "$status" != 3 ]; then \
            echo "hcrmp_data.sim.native does not import: see the traceback above"; \
        elif [ ! -f "$include/Python.h" ]; then \
            echo "C kernels not built: no Python.h in $include: install the Python headers (python3-dev on Debian)"; \
        elif ! command -v gcc >/dev/null; then \
            echo "C kernels not built: no C compiler: install gcc"; \
        else \
            echo "C kernels not built: rebuild with 'pip install -v .' to see the compiler's error"; \
        fi; \
        exit 1; }


FROM python:3.11-slim-bookworm

# libsumo and pyarrow link libatomic, X11 and libGL (libsumo never opens a display). libGL.so.1 and libGLX.so.0
# come from the build stage: their packages would also pull Mesa and LLVM (165 MB), which nothing here loads.
# apt-get clean: not every base image drops the downloaded packages by itself.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends libatomic1 libglvnd0 libx11-6 libxext6 libxrender1 libexpat1 \
    && apt-get clean \
    && rm -rf /var/lib/apt/lists/*
COPY --from=build /opt/gl/ /usr/local/lib/
COPY --from=build /opt/venv /opt/venv

ENV PATH=/opt/venv/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1

# The runtime libraries load, and the C kernels with them.
RUN ldconfig \
    && python -I -c "import libsumo, torch, faiss; from hcrmp_data.sim import native; assert native.kernels() == 'c'" \
    && useradd --create-home --uid 1000 --user-group hcrmp \
    && mkdir -p /results \
    && chown hcrmp:hcrmp /results

# The knowledge-base corpus, the pipeline profiles (a profile's paths are relative to this folder) and the
# reference checkpoints.
WORKDIR /opt/hcrmp
COPY kb ./kb
COPY pipelines ./pipelines
COPY checkpoints ./checkpoints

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
