"""The cross builds link nothing of the Linux host's Python (scripts/cross_wheels.py).

CMake's FindPython asks a python3.X-config found on PATH for the libraries a static libpython
needs, and links them: a host's config answers `-ldl -lm`, which no Windows linker has. pyenv
puts such a config first on PATH for every process it starts, so `scripts/test` run from a
pyenv Python failed to link the Windows core. Here a config tool like the host's is first on
PATH while each target's build folder is configured for real (cmake with the zig toolchain),
and the module's link line is read from the build.ninja it wrote.
"""

from __future__ import annotations

import os
import re
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))

import cross_wheels  # noqa: E402  (scripts/ is not a package)

MINOR = f"{sys.version_info.major}.{sys.version_info.minor}"
HOST_LIBS = "-ldl -lm"


def host_like_config(folder: Path) -> Path:
    """python3.X-config answering as this Linux host's does, in folder/bin."""
    prefix = sysconfig.get_config_var("prefix")
    answers = {
        "--prefix": prefix, "--exec-prefix": prefix,
        "--abiflags": sysconfig.get_config_var("ABIFLAGS") or "",
        "--includes": f"-I{sysconfig.get_paths()['include']}",
        "--extension-suffix": sysconfig.get_config_var("EXT_SUFFIX"),
        "--configdir": sysconfig.get_config_var("LIBPL"),
        "--libs": HOST_LIBS, "--ldflags": HOST_LIBS,
    }
    cases = "".join(f'  {flag}) echo "{value}" ;;\n' for flag, value in answers.items())
    script = folder / "bin" / f"python{MINOR}-config"
    script.parent.mkdir(parents=True)
    script.write_text(f'#!/bin/sh\ncase "$1" in\n{cases}  *) exit 1 ;;\nesac\n')
    script.chmod(0o755)
    return script


def link_line(build: Path) -> str:
    ninja = (build / "build.ninja").read_text()
    found = re.search(r"^build _core[^:]*: CXX_MODULE_LIBRARY_LINKER.*\n((?:  .*\n)+)", ninja,
                      re.M)
    assert found, f"{build / 'build.ninja'}: no rule for the _core module"
    libraries = re.search(r"^  LINK_LIBRARIES = (.*)$", found[1], re.M)
    assert libraries, found[0]
    return libraries[1]


TARGETS = [(name, python) for name, platform in cross_wheels.PLATFORMS.items()
           for python in platform.pythons]


@pytest.mark.parametrize("name, python", [t for t in TARGETS if t[1] == MINOR])
def test_a_cross_built_core_links_no_host_library_with_a_config_tool_on_path(
        name, python, tmp_path, monkeypatch):
    config = host_like_config(tmp_path / "host")
    monkeypatch.setenv("PATH", f"{config.parent}{os.pathsep}{os.environ['PATH']}")
    build = cross_wheels.configure_module(cross_wheels.PLATFORMS[name], python,
                                          tmp_path / "work")
    cache = (build / "CMakeCache.txt").read_text()
    line = link_line(build)
    assert not {"-ldl", "-lm"} & set(line.split()), line
    if name.startswith("windows"):
        assert f"_Python_CONFIG:INTERNAL={config}" in cache, "the config tool was not found"
        assert f"libpython{python.replace('.', '')}.a" in line, line
