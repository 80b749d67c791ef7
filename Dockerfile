# ocqs: the planning service (API on 8000) with its browser viewer (8080).
#   docker build -t ocqs .
#   docker run --rm -p 8000:8000 -e OCQS_API_KEYS=KEY -e OCQS_VIEWER=false ocqs   # with access keys
#   docker run --rm -p 8000:8000 -p 8080:8080 -e OCQS_ALLOW_OPEN=1 ocqs          # open: a trusted network only
# Off loopback the service refuses to start without OCQS_API_KEYS (and the viewer, which has
# no access control, without OCQS_ALLOW_OPEN=1). Plans are kept in SQLite under the volume.
# tests/test_packaging.py replays this recipe without Docker: keep the dependency install and
# the package install as `pip install` lines, and the CMD in exec form.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_ROOT_USER_ACTION=ignore

RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin ocqs
RUN mkdir -p /home/ocqs/.local/share/ocqs && chown -R ocqs:ocqs /home/ocqs/.local

WORKDIR /app

# Dependencies first, from pyproject.toml and requirements.lock alone: this layer is rebuilt
# only when they change. The runtime dependencies and the "refine" extra (so that requests
# may ask for refinement), each at the exact version of the lock: the lock is the constraint
# (-c), so the image gets the lock's versions without the test, bench and ray extras it also pins.
COPY pyproject.toml requirements.lock ./
RUN python -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb'))['project']; print('\n'.join(p['dependencies'] + p['optional-dependencies']['refine']))" > requirements.txt \
 && pip install -c requirements.lock -r requirements.txt

# Then the code, installed without its dependencies (already there).
COPY . .
RUN pip install --no-deps . \
 && rm -rf build ./*.egg-info

# The planner's kernels compiled ahead of time into the installed package (numba's pycc; it
# needs a C compiler for this step alone, removed after it): a process plans without importing
# numba or compiling anything, from its first request (-P: the installed package, not ./planner).
RUN apt-get update && apt-get install -y --no-install-recommends gcc libc6-dev \
 && python -P -m planner kernels build \
 && apt-get purge -y --auto-remove gcc libc6-dev && rm -rf /var/lib/apt/lists/*

USER ocqs

# Bind every interface inside the container; one viewer per process, so one process per container.
# PYTHONSAFEPATH: no Python here puts its working directory (/app, the copied source) first on
# its path. The planning workers fork from a forkserver started with `python -c`, which did
# (Python 3.11's forkserver ignores the parent's path): they ran /app's source, without the
# kernels compiled into the installed package, and compiled them again on the first start.
ENV PYTHONSAFEPATH=1 \
    OCQS_HOST=0.0.0.0 \
    OCQS_PORT=8000 \
    OCQS_VIEWER=true \
    OCQS_VIEWER_HOST=0.0.0.0 \
    OCQS_VIEWER_PORT=8080

# the plan store's default folder (OCQS_DATA_DIR) for the ocqs user
VOLUME /home/ocqs/.local/share/ocqs

EXPOSE 8000 8080

HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import os, sys, urllib.request; url = 'http://127.0.0.1:%s/health' % os.environ.get('OCQS_PORT', '8000'); sys.exit(0 if urllib.request.urlopen(url, timeout=4).status == 200 else 1)"]

CMD ["ocqs", "serve", "--host", "0.0.0.0"]
