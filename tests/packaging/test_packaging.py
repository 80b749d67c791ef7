"""Packaging (issue 6): the Dockerfile's recipe and the README's examples, run for real.

There is no Docker engine on these machines, so the Dockerfile is replayed instead: its
instructions are parsed, its ``COPY`` lines copy the build context (filtered by
``.dockerignore``) into a staging folder that stands for ``WORKDIR``, its ``pip install``
lines run in a fresh virtual environment, and its exec-form ``CMD`` is started with that
environment's ``bin`` first on ``PATH`` (on a free loopback port rather than 0.0.0.0), then
``/health`` and the ``HEALTHCHECK`` itself are checked. The wheel is built from the same
context and its contents checked. The README's ``curl`` commands (and its httpx client) run
as written against a server on port 8000, or on a free port substituted for 8000 when that
one is taken.

The fresh install takes a minute or so (pip reuses what it can): these tests carry the
``packaging`` marker, and ``make test`` runs them with the rest.
"""

from __future__ import annotations

import fnmatch
import json
import os
import re
import shlex
import shutil
import socket
import subprocess
import sys
import time
import zipfile
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCKERFILE = ROOT / "Dockerfile"
README = ROOT / "README.md"

pytestmark = pytest.mark.packaging

# Commands of RUN lines (each part of an `a && b`) the replay does not execute: they change the
# machine (users, folders, Debian's packages: the C compiler the kernels' build needs is on this
# machine already), not the Python environment; and those it runs in the fresh environment.
SYSTEM_COMMANDS = {"useradd", "adduser", "groupadd", "addgroup", "chown", "mkdir", "apt-get"}
PYTHON_COMMANDS = {"python", "pip", "rm"}


# ---- the Dockerfile, parsed -----------------------------------------------------------


def dockerfile_instructions(text: str) -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) in order; continuation lines joined, comments dropped."""
    out: list[tuple[str, str]] = []
    logical = ""
    for raw in text.splitlines():
        line = raw.strip()
        if not logical and (not line or line.startswith("#")):
            continue
        if logical and line.startswith("#"):  # a comment inside a continued instruction
            continue
        if line.endswith("\\"):
            logical += line[:-1] + " "
            continue
        logical += line
        word, _, rest = logical.strip().partition(" ")
        out.append((word.upper(), rest.strip()))
        logical = ""
    assert not logical, "the Dockerfile ends inside a continued line"
    return out


def env_pairs(args: str) -> dict[str, str]:
    """``ENV K=V K2="V 2"`` (or the legacy ``ENV K V``)."""
    words = shlex.split(args)
    if words and "=" not in words[0]:
        return {words[0]: " ".join(words[1:])}
    return dict(w.split("=", 1) for w in words)


def exec_form(args: str) -> list[str]:
    value = json.loads(args)
    assert isinstance(value, list) and all(isinstance(x, str) for x in value), f"not exec form: {args}"
    return value


def healthcheck_command(args: str) -> list[str]:
    """The exec-form command of ``HEALTHCHECK [--options] CMD [...]``."""
    _, sep, cmd = args.partition("CMD ")
    assert sep, f"HEALTHCHECK without CMD: {args}"
    return exec_form(cmd.strip())


@pytest.fixture(scope="module")
def instructions() -> list[tuple[str, str]]:
    return dockerfile_instructions(DOCKERFILE.read_text(encoding="utf-8"))


def first(instructions, name: str) -> int:
    return next(i for i, (word, _) in enumerate(instructions) if word == name)


def indices(instructions, name: str, contains: str = "") -> list[int]:
    return [i for i, (word, args) in enumerate(instructions) if word == name and contains in args]


# ---- the recipe's shape ---------------------------------------------------------------


def test_dockerfile_builds_on_slim_python(instructions):
    froms = indices(instructions, "FROM")
    assert len(froms) == 1 and froms[0] == 0
    assert re.fullmatch(r"python:3\.1[1-9]-slim", instructions[0][1].split()[0]), instructions[0][1]


def test_dockerfile_installs_dependencies_before_copying_the_code(instructions):
    copy_pyproject = indices(instructions, "COPY", "pyproject.toml")
    copy_all = [i for i, (w, a) in enumerate(instructions) if w == "COPY" and a.split()[0] == "."]
    installs = indices(instructions, "RUN", "pip install")
    assert copy_pyproject and copy_all and len(installs) == 2
    deps, package = installs
    assert copy_pyproject[0] < deps < copy_all[0] < package, "dependencies must be installed from pyproject.toml alone"
    assert "--no-deps" in instructions[package][1]


def test_dockerfile_runs_as_a_non_root_user(instructions):
    users = indices(instructions, "USER")
    assert users, "no USER: the service would run as root"
    user = instructions[users[-1]][1]
    assert user not in ("root", "0")
    assert users[-1] > max(indices(instructions, "RUN")), "the last RUN must come before USER"
    assert any(user in a for w, a in instructions if w == "RUN"), f"user {user!r} is never created"


def test_dockerfile_exposes_both_ports_and_checks_health(instructions):
    exposed = {p.split("/")[0] for i in indices(instructions, "EXPOSE") for p in instructions[i][1].split()}
    assert {"8000", "8080"} <= exposed
    health = indices(instructions, "HEALTHCHECK")
    assert len(health) == 1
    assert "/health" in " ".join(healthcheck_command(instructions[health[0]][1]))


def test_dockerfile_cmd_serves_on_every_interface(instructions):
    cmd = exec_form(instructions[indices(instructions, "CMD")[-1]][1])
    assert cmd[:2] == ["ocqs", "serve"]
    assert "--host" in cmd and cmd[cmd.index("--host") + 1] == "0.0.0.0"
    env = {}
    for i in indices(instructions, "ENV"):
        env.update(env_pairs(instructions[i][1]))
    # The viewer is a second server in the same process: inside a container it must listen on
    # every interface too, or the published port 8080 reaches nothing.
    assert env.get("OCQS_VIEWER", "").lower() in ("1", "true", "yes", "on")
    assert env.get("OCQS_VIEWER_HOST") == "0.0.0.0"


# ---- the replay -----------------------------------------------------------------------


def dockerignore_patterns() -> list[str]:
    path = ROOT / ".dockerignore"
    if not path.exists():
        return []
    lines = [ln.strip() for ln in path.read_text(encoding="utf-8").splitlines()]
    return [ln.rstrip("/") for ln in lines if ln and not ln.startswith("#")]


def ignored(rel: str, patterns: list[str]) -> bool:
    """Docker's rule, enough of it for this project: a pattern matches the path or one of its
    parents; ``**/`` matches any depth. (Exceptions with ``!`` are not used here.)"""
    parts = rel.split("/")
    prefixes = ["/".join(parts[: k + 1]) for k in range(len(parts))]
    for pat in patterns:
        assert not pat.startswith("!"), "the replay does not know .dockerignore exceptions"
        for pre in prefixes:
            if fnmatch.fnmatch(pre, pat):
                return True
            if pat.startswith("**/") and fnmatch.fnmatch(pre.rsplit("/", 1)[-1], pat[3:]):
                return True
    return False


def copy_context(src: str, dest: Path) -> None:
    patterns = dockerignore_patterns()
    if src != ".":
        assert not ignored(src, patterns), f"COPY {src}: excluded by .dockerignore"
        target = dest / Path(src).name if dest.is_dir() else dest
        shutil.copy2(ROOT / src, target)
        return
    for dirpath, dirnames, filenames in os.walk(ROOT):
        rel_dir = os.path.relpath(dirpath, ROOT)
        rel_dir = "" if rel_dir == "." else rel_dir
        dirnames[:] = [d for d in dirnames if not ignored(f"{rel_dir}/{d}".lstrip("/"), patterns)]
        for name in filenames:
            rel = f"{rel_dir}/{name}".lstrip("/")
            if not ignored(rel, patterns):
                (dest / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(ROOT / rel, dest / rel)


def clean_env(venv: Path, extra: dict[str, str]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    env.update(extra)
    env["VIRTUAL_ENV"] = str(venv)
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}"
    return env


class Replay:
    def __init__(self, workdir: Path, venv: Path, env: dict[str, str], cmd: list[str], healthcheck: list[str]):
        self.workdir, self.venv, self.env, self.cmd, self.healthcheck = workdir, venv, env, cmd, healthcheck

    def has_module(self, name: str) -> bool:
        """Whether the installed package provides top-level module ``name``."""
        code = f"import importlib.util, sys; sys.exit(0 if importlib.util.find_spec({name!r}) else 1)"
        return subprocess.run([str(self.venv / "bin" / "python"), "-I", "-c", code], cwd=self.venv,
                              capture_output=True, timeout=60).returncode == 0


@pytest.fixture(scope="module")
def replay(instructions, tmp_path_factory) -> Replay:
    """The image, as far as Python sees it: the recipe run into a fresh virtual environment."""
    base = tmp_path_factory.mktemp("image")
    venv = base / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    stage = base / "app"
    stage.mkdir()
    workdir: Path | None = None
    docker_env: dict[str, str] = {}
    cmd: list[str] = []
    healthcheck: list[str] = []
    for word, args in instructions:
        if word == "ENV":
            docker_env.update(env_pairs(args))
        elif word == "WORKDIR":
            assert workdir is None and args.startswith("/"), "one absolute WORKDIR, please"
            workdir = stage
        elif word == "COPY":
            assert workdir is not None, "COPY before WORKDIR"
            *sources, dest = shlex.split(args)
            assert not dest.startswith("/") and not any(s.startswith("--") for s in sources), \
                f"the replay copies relative to WORKDIR only: COPY {args}"
            for src in sources:
                copy_context(src, (workdir / dest).resolve())
        elif word == "RUN":
            for part in args.split("&&"):
                program, *words = shlex.split(part)
                if program in SYSTEM_COMMANDS or (program == "rm" and any(w.startswith("/") for w in words)):
                    continue
                assert program in PYTHON_COMMANDS, f"the replay does not know how to run: RUN {part}"
                done = subprocess.run(["sh", "-c", part], cwd=workdir, env=clean_env(venv, docker_env),
                                      capture_output=True, text=True, timeout=900)
                assert done.returncode == 0, f"RUN {part}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
        elif word == "CMD":
            cmd = exec_form(args)
        elif word == "HEALTHCHECK":
            healthcheck = healthcheck_command(args)
    assert workdir is not None and cmd and healthcheck
    return Replay(workdir, venv, docker_env, cmd, healthcheck)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_is_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


@contextmanager
def running(cmd: list[str], cwd: Path, env: dict[str, str], port: int, logfile: Path, timeout: float = 120.0):
    """Start ``cmd``; yield once ``/health`` on ``port`` answers 200; stop it afterwards."""
    log = logfile.open("w+")
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + timeout
        while True:
            if proc.poll() is not None:
                log.seek(0)
                pytest.fail(f"{cmd} exited with {proc.returncode}:\n{log.read()[-4000:]}")
            try:
                if httpx.get(f"http://127.0.0.1:{port}/health", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                log.seek(0)
                pytest.fail(f"{cmd}: /health did not answer within {timeout} s:\n{log.read()[-4000:]}")
            time.sleep(0.3)
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        log.close()


def viewer_answers(port: int, timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/", timeout=5).status_code == 200:
                return True
        except httpx.HTTPError:
            pass
        time.sleep(0.5)
    return False


def project_version() -> str:
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    return re.search(r'^version\s*=\s*"([^"]+)"', text, re.M).group(1)


def test_replayed_image_has_the_package_installed_not_the_source(replay):
    venv_python = replay.venv / "bin" / "python"
    done = subprocess.run([str(venv_python), "-I", "-c",
                           "import importlib.metadata as m, planner, server; "
                           "print(m.version('ocqs')); print(planner.__file__); print(server.__file__)"],
                          cwd=replay.workdir, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    version, *files = done.stdout.split()
    assert version == project_version()
    for f in files:
        assert Path(f).is_relative_to(replay.venv), f"{f} is not the installed copy"
    assert shutil.which(replay.cmd[0], path=str(replay.venv / "bin")), f"{replay.cmd[0]} is not installed"


def test_replayed_image_has_its_kernels_compiled_ahead_of_time(replay):
    """The image's RUN line built the kernels' extension module into the installed package:
    a plan there never imports numba (nor compiles anything)."""
    venv_python = replay.venv / "bin" / "python"
    done = subprocess.run([str(venv_python), "-I", "-m", "planner", "kernels", "status"], cwd=replay.workdir,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("kernels: aot"), done.stdout
    code = ("import sys, planner; from planner.wire import PUMA_EXAMPLE, PlanRequest, plan_request; "
            "r = plan_request(PlanRequest.model_validate(PUMA_EXAMPLE)); "
            "print(r.report.checks.ok, 'numba' in sys.modules, planner.__file__)")
    done = subprocess.run([str(venv_python), "-I", "-c", code], cwd=replay.workdir, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    ok, numba_loaded, where = done.stdout.split()
    assert (ok, numba_loaded) == ("True", "False"), done.stdout
    assert Path(where).is_relative_to(replay.venv)


def test_replayed_planning_workers_import_the_installed_package(replay):
    """The service's planning workers fork from a forkserver, a `python -c` started in the
    working directory, which holds the copied source: with the image's environment they too
    import the installed package (and its compiled kernels), not /app's copy."""
    script = replay.venv.parent / "workers.py"
    script.write_text("import multiprocessing as mp\n"
                      "if __name__ == '__main__':\n"
                      "    ctx = mp.get_context('forkserver')\n"
                      "    ctx.set_forkserver_preload(['server.services.warm'])\n"
                      "    with ctx.Pool(1) as pool:\n"
                      "        print(pool.apply(eval, (\"__import__('planner').__file__\",)))\n"
                      "        print(pool.apply(eval, (\"__import__('planner.compiled').compiled.mode()\",)))\n")
    done = subprocess.run([str(replay.venv / "bin" / "python"), str(script)], cwd=replay.workdir,
                          env=clean_env(replay.venv, replay.env), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    where, kernels = done.stdout.split()
    assert Path(where).is_relative_to(replay.venv), f"a planning worker imported {where}"
    assert kernels == "aot"


def test_wheel_builds_and_carries_the_data_files(replay, tmp_path):
    done = subprocess.run([str(replay.venv / "bin" / "python"), "-m", "pip", "wheel", "--no-deps", "--quiet",
                           "--wheel-dir", str(tmp_path), str(replay.workdir)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    (wheel,) = tmp_path.glob("ocqs-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "planner/robots/data/puma600.urdf" in names
    assert any(n.startswith("server/") for n in names)
    # Every file of the packages (code, URDFs, the page's static files) ships in the wheel,
    # not only in the clone.
    for folder in ("planner", "server", "viewer", "static"):
        for path in (ROOT / folder).rglob("*") if (ROOT / folder).is_dir() else ():
            built = path.name.startswith("_kernels_")  # compiled into the installed package, not shipped
            if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc" and not built:
                rel = path.relative_to(ROOT).as_posix()
                assert any(n == rel or n.endswith("/" + rel) for n in names), f"{rel} is not in the wheel"


def test_replayed_cmd_answers_health_and_its_healthcheck_passes(replay):
    port, viewer_port = free_port(), free_port()
    env = clean_env(replay.venv, {**replay.env, "OCQS_HOST": "127.0.0.1", "OCQS_PORT": str(port),
                                  "OCQS_VIEWER_HOST": "127.0.0.1", "OCQS_VIEWER_PORT": str(viewer_port)})
    cmd = ["127.0.0.1" if a == "0.0.0.0" else a for a in replay.cmd]
    # the image's kernels were compiled when it was built: its workers are warm within seconds
    with running(cmd, replay.workdir, env, port, replay.venv.parent / "server.log", timeout=120.0):
        health = httpx.get(f"http://127.0.0.1:{port}/health", timeout=10).json()
        assert health["status"] == "ok"
        assert health["version"] == project_version()
        assert health["viewer_port"] is not None, "the Dockerfile turns the viewer on"
        check = subprocess.run(replay.healthcheck, env=env, cwd=replay.workdir, capture_output=True, text=True,
                               timeout=30)
        assert check.returncode == 0, check.stderr
        docs = httpx.get(f"http://127.0.0.1:{port}/docs", timeout=10)
        assert docs.status_code == 200 and "swagger" in docs.text.lower()
        if any((ROOT / d / "index.html").exists() for d in ("static", "server/static")):
            page = httpx.get(f"http://127.0.0.1:{port}/", timeout=10)
            assert page.status_code == 200 and "html" in page.headers["content-type"]
        if replay.has_module("viewer"):
            assert viewer_answers(health["viewer_port"]), f"no viewer on port {health['viewer_port']}"
    # The healthcheck fails when nothing answers (so it does check something).
    assert subprocess.run(replay.healthcheck, env=env, capture_output=True, timeout=30).returncode != 0


# ---- the README's examples, as written ------------------------------------------------


def code_blocks(markdown: str) -> list[tuple[str, str]]:
    """(language, text) of every fenced block and every indented block outside fences."""
    blocks: list[tuple[str, str]] = []
    lines = markdown.splitlines()
    i = 0
    previous_blank = True
    while i < len(lines):
        line = lines[i]
        fence = re.match(r"^(```+|~~~+)\s*([\w+-]*)", line)
        if fence:
            mark, lang = fence.group(1), fence.group(2).lower()
            body = []
            i += 1
            while i < len(lines) and not lines[i].startswith(mark):
                body.append(lines[i])
                i += 1
            blocks.append((lang, "\n".join(body)))
            i += 1
            previous_blank = True
            continue
        if previous_blank and line.startswith("    ") and line.strip():
            body = []
            while i < len(lines) and (lines[i].startswith("    ") or not lines[i].strip()):
                body.append(lines[i][4:])
                i += 1
            blocks.append(("", "\n".join(body).rstrip()))
            previous_blank = False
            continue
        previous_blank = not line.strip()
        i += 1
    return blocks


def shell_commands(text: str) -> list[str]:
    """Logical shell lines of a block (continuations joined)."""
    out, current = [], ""
    for line in text.splitlines():
        current += line.rstrip()
        if current.endswith("\\"):
            current = current[:-1] + " "
            continue
        if current.strip():
            out.append(current.strip())
        current = ""
    return out


def readme_curl_commands() -> list[str]:
    text = README.read_text(encoding="utf-8")
    cmds = []
    for lang, block in code_blocks(text):
        if lang in ("", "bash", "sh", "shell", "console"):
            cmds += [c.removeprefix("$ ") for c in shell_commands(block) if c.removeprefix("$ ").startswith("curl ")]
    return cmds


def readme_client_blocks() -> list[str]:
    return [b for lang, b in code_blocks(README.read_text(encoding="utf-8"))
            if lang == "python" and re.search(r"(localhost|127\.0\.0\.1):8000", b)]


@pytest.fixture(scope="module")
def readme_server(tmp_path_factory):
    """The service as ``ocqs serve`` runs it, on 8000 when that is free; yields its port."""
    port = 8000 if port_is_free(8000) else free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("OCQS_")}
    data = tmp_path_factory.mktemp("readme-data")  # a fresh machine's: robots the README registers start anew
    env.update(OCQS_VIEWER="false", OCQS_PORT=str(port), OCQS_DATA_DIR=str(data))
    cmd = [sys.executable, "-m", "server", "serve", "--port", str(port)]
    with running(cmd, ROOT, env, port, tmp_path_factory.mktemp("readme") / "server.log"):
        yield port


def with_port(command: str, port: int) -> str:
    return re.sub(r"(localhost|127\.0\.0\.1):8000\b", rf"\g<1>:{port}", command)


def test_readme_has_curl_examples_for_plan_and_health():
    cmds = readme_curl_commands()
    assert any("/plan" in c for c in cmds), cmds
    assert any("/health" in c for c in cmds), cmds
    for c in cmds:
        assert re.search(r"(localhost|127\.0\.0\.1):8000\b", c), f"a README curl example not on port 8000: {c}"


@pytest.mark.parametrize("command", readme_curl_commands())
def test_readme_curl_example_works_as_written(command, readme_server):
    assert shutil.which("curl"), "curl is missing"
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    done = subprocess.run(["bash", "-c", with_port(command, readme_server)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, f"{command}\n{done.stderr}"
    out = done.stdout.strip()
    assert out, f"{command}: no output"
    try:
        body = json.loads(out)
    except json.JSONDecodeError:
        return  # a command that prints something other than JSON: its exit status said enough
    if isinstance(body, dict):
        assert "detail" not in body, f"{command}: the service answered an error: {out[:1000]}"
        if "report" in body:
            assert body["report"]["checks"]["ok"] is True
            assert body["total_time"] > 0
        if "status" in body:
            assert body["status"] == "ok"


@pytest.mark.parametrize("index", range(len(readme_client_blocks())))
def test_readme_python_client_works_as_written(index, readme_server):
    code = with_port(readme_client_blocks()[index], readme_server)
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
