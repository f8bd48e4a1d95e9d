"""Headless OpenGL backend selection for pyrender (EGL first, OSMesa as a fallback).

PyOpenGL binds its platform (``PYOPENGL_PLATFORM``) once, when ``OpenGL`` is first
imported, so the choice is made here, before pyrender is imported, from the shared
libraries that are actually present. A variable the user has set is respected.
"""

from __future__ import annotations

import ctypes.util
import os
import sys
from pathlib import Path

from synergy_core.errors import SynergyError, require

#: Debian packages each platform needs, by the shared library that proves it is there.
PLATFORM_LIBRARIES: dict[str, dict[str, str]] = {
    "egl": {"EGL": "libegl1", "GL": "libgl1", "EGL_mesa": "libegl-mesa0"},
    "osmesa": {"OSMesa": "libosmesa6", "GL": "libgl1"},
}
#: Where glvnd looks for EGL vendor files; the NVIDIA driver ships its own vendor file.
EGL_VENDOR_DIRS = ("/usr/share/glvnd/egl_vendor.d", "/etc/glvnd/egl_vendor.d")
DRI_PACKAGE = "libgl1-mesa-dri"
APT_COMMAND = "apt-get install -y libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libosmesa6"


class BackendError(SynergyError, RuntimeError):
    """No headless OpenGL platform is usable. The message lists the missing packages."""


def _has_egl_vendor() -> bool:
    dirs = [Path(d) for d in EGL_VENDOR_DIRS]
    extra = os.environ.get("__EGL_VENDOR_LIBRARY_FILENAMES")
    return bool(extra) or any(d.is_dir() and any(d.glob("*.json")) for d in dirs)


def missing_packages(platform: str) -> list[str]:
    """Debian packages missing for ``platform`` ("egl" or "osmesa"), by library probe."""
    if platform not in PLATFORM_LIBRARIES:
        raise BackendError(f"unknown OpenGL platform {platform!r}; use 'egl' or 'osmesa'")
    missing = []
    for lib, package in PLATFORM_LIBRARIES[platform].items():
        if lib == "EGL_mesa":
            if not _has_egl_vendor():
                missing.append(package)
        elif ctypes.util.find_library(lib) is None:
            missing.append(package)
    return missing


def select_platform(preferred: str | None = None) -> str:
    """Choose and set ``PYOPENGL_PLATFORM`` before pyrender is imported.

    Parameters
    ----------
    preferred : {"egl", "osmesa"}, optional
        Platform to use; by default ``$PYOPENGL_PLATFORM`` if set, else EGL when its
        libraries are present, else OSMesa.

    Returns
    -------
    str
        The platform in use.

    Raises
    ------
    BackendError
        When no platform has its libraries, naming the Debian packages to install,
        or when OpenGL was already imported under another platform.
    """
    chosen = preferred or os.environ.get("PYOPENGL_PLATFORM")
    if chosen is None:
        report = {p: missing_packages(p) for p in PLATFORM_LIBRARIES}
        usable = [p for p, miss in report.items() if not miss]
        if not usable:
            lines = "; ".join(f"{p} needs {', '.join(m)}" for p, m in report.items())
            raise BackendError(
                f"no headless OpenGL platform for rendering ({lines}). "
                f"Install the system packages: {APT_COMMAND}"
            )
        chosen = usable[0]
    elif chosen in PLATFORM_LIBRARIES and (miss := missing_packages(chosen)):
        raise BackendError(
            f"OpenGL platform {chosen!r} needs the missing system packages {', '.join(miss)} "
            f"(and {DRI_PACKAGE} for the Mesa drivers): {APT_COMMAND}"
        )
    bound = os.environ.get("PYOPENGL_PLATFORM")
    if "OpenGL" in sys.modules and bound not in (None, chosen):
        raise BackendError(
            f"OpenGL is already imported with PYOPENGL_PLATFORM={bound!r}; "
            f"cannot switch to {chosen!r} in this process"
        )
    os.environ["PYOPENGL_PLATFORM"] = chosen
    return chosen


def pyrender_module():
    """Import pyrender after choosing the platform; clear errors when anything is missing."""
    select_platform()
    return require("pyrender", "render", "Rendering stimuli")


def offscreen_renderer(width: int, height: int):
    """A pyrender ``OffscreenRenderer`` of ``width`` x ``height`` pixels.

    Raises
    ------
    BackendError
        When the OpenGL context cannot be created (for instance the Mesa DRI drivers,
        Debian package ``libgl1-mesa-dri``, are missing).
    """
    pyrender = pyrender_module()
    try:
        return pyrender.OffscreenRenderer(int(width), int(height))
    except Exception as err:  # PyOpenGL raises assorted types for a missing driver
        platform = os.environ.get("PYOPENGL_PLATFORM")
        raise BackendError(
            f"cannot create a {width}x{height} OpenGL context with PYOPENGL_PLATFORM={platform!r} "
            f"({type(err).__name__}: {err}). Check the system packages: {APT_COMMAND}"
        ) from err
