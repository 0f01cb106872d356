"""Headless OpenGL selection: settle MUJOCO_GL before mujoco or dm_control is imported.

The user's MUJOCO_GL is respected (a PYOPENGL_PLATFORM contradicting it, e.g. inherited from a parent
process, is made to agree, as PyOpenGL would otherwise refuse it); a lone PYOPENGL_PLATFORM of egl or
osmesa counts as the user's choice. Otherwise EGL is used when an EGL display can be initialised
(Mesa's llvmpipe works without a GPU), falling back to OSMesa; when neither library loads, rendering
raises `RenderBackendError` naming both, while physics still works.

mujoco reads MUJOCO_GL once, when it is imported: a program that imports mujoco before mjlearn (and
sets no MUJOCO_GL) gets a clear error on its first render instead of a GL failure deep inside mujoco.

A MUJOCO_GL that mujoco or dm_control would refuse (`MUJOCO_GL=bogus`: both raise on import, so not
even physics would run) is set aside: rendering is disabled for mujoco's import, every verb that renders
nothing works, and the first render (or `check_video`, before any work) raises `RenderBackendError`
naming the value and the valid ones. The value is kept in MJLEARN_INVALID_MUJOCO_GL for child processes.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

from mjlearn.errors import EnvironmentIOError

_HEADLESS = ("egl", "osmesa")
_BACKENDS = (*_HEADLESS, "glfw")  # what a user may choose
# MUJOCO_GL values that mujoco and dm_control both accept: the backends, glfw's synonyms, and "off"
_GLFW_SYNONYMS = ("on", "enable", "enabled", "true", "1")
_DISABLED = ("off", "disable", "disabled", "false", "0")
_INVALID = "MJLEARN_INVALID_MUJOCO_GL"  # an unusable MUJOCO_GL the user set, kept for child processes
# Whether mujoco was imported before a backend was chosen, so that it will not see our choice.
_MUJOCO_IMPORTED_FIRST = "mujoco" in sys.modules and not os.environ.get("MUJOCO_GL")


class RenderBackendError(EnvironmentIOError):
    """No headless OpenGL backend could be started."""


def _egl_works() -> bool:
    """Whether libEGL loads and a device display initialises, as MuJoCo's EGL context does it."""
    name = ctypes.util.find_library("EGL") or "libEGL.so.1"
    try:
        egl = ctypes.CDLL(name)
    except OSError:
        return False
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    query_ptr = egl.eglGetProcAddress(b"eglQueryDevicesEXT")
    display_ptr = egl.eglGetProcAddress(b"eglGetPlatformDisplayEXT")
    if not (query_ptr and display_ptr):
        return False
    query = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_int))(
        query_ptr
    )
    get_display = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_uint, ctypes.c_void_p, ctypes.c_void_p)(
        display_ptr
    )
    devices = (ctypes.c_void_p * 8)()
    count = ctypes.c_int()
    if not query(8, devices, ctypes.byref(count)) or count.value == 0:
        return False
    egl.eglInitialize.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    egl.eglTerminate.argtypes = [ctypes.c_void_p]
    platform_device = 0x313F  # EGL_PLATFORM_DEVICE_EXT
    for device in devices[: count.value]:
        display = get_display(platform_device, device, None)
        major, minor = ctypes.c_int(), ctypes.c_int()
        if display and egl.eglInitialize(display, ctypes.byref(major), ctypes.byref(minor)):
            egl.eglTerminate(display)
            return True
    return False


def _osmesa_works() -> bool:
    name = ctypes.util.find_library("OSMesa") or "libOSMesa.so.8"
    try:
        ctypes.CDLL(name)
    except OSError:
        return False
    return True


def select_backend() -> str | None:
    """Set MUJOCO_GL (and PYOPENGL_PLATFORM) unless the user already did; return the backend or None.

    A user's MUJOCO_GL is lower-cased (mujoco accepts "EGL", dm_control does not); one neither accepts
    is replaced by "disable" (see the module docstring) and None returned."""
    requested = os.environ.get("MUJOCO_GL", "").strip().lower()
    if requested and requested not in (*_BACKENDS, *_GLFW_SYNONYMS, *_DISABLED):
        os.environ[_INVALID] = os.environ["MUJOCO_GL"]
        os.environ["MUJOCO_GL"] = "disable"
        return None
    if requested:
        os.environ["MUJOCO_GL"] = requested
        if requested not in _DISABLED:
            os.environ.pop(_INVALID, None)  # a parent's bad value, overridden by a good one
    chosen = os.environ.get("MUJOCO_GL") or (
        os.environ.get("PYOPENGL_PLATFORM") if os.environ.get("PYOPENGL_PLATFORM") in _HEADLESS else None
    )
    if chosen:
        os.environ["MUJOCO_GL"] = chosen
        if chosen in _HEADLESS:
            os.environ["PYOPENGL_PLATFORM"] = chosen
        return chosen
    for backend, works in (("egl", _egl_works), ("osmesa", _osmesa_works)):
        if works():
            os.environ["MUJOCO_GL"] = os.environ["PYOPENGL_PLATFORM"] = backend
            return backend
    return None


def require_backend() -> str:
    """The GL backend in use, or a clear error when neither EGL nor OSMesa could be found, the user's
    MUJOCO_GL is not a backend, or rendering is disabled."""
    backend = os.environ.get("MUJOCO_GL")
    valid = ", ".join(_BACKENDS)
    if _INVALID in os.environ:
        raise RenderBackendError(
            f"MUJOCO_GL={os.environ[_INVALID]!r} is not an OpenGL backend: set it to one of {valid} "
            "(or unset it for mjlearn to choose EGL, else OSMesa)"
        )
    if backend in _DISABLED:
        raise RenderBackendError(
            f"rendering is disabled by MUJOCO_GL={backend}: set it to one of {valid}, or unset it"
        )
    if not backend:
        raise RenderBackendError(
            "no headless OpenGL backend: EGL (libEGL, e.g. Debian's libegl1 + libegl-mesa0) did not "
            "initialise and OSMesa (Debian's libosmesa6) is not installed; install one, or set MUJOCO_GL"
        )
    if _MUJOCO_IMPORTED_FIRST:
        raise RenderBackendError(
            f"mujoco was imported before mjlearn, so it did not see MUJOCO_GL={backend} (EGL, with OSMesa "
            "as the fallback) chosen by mjlearn: import mjlearn first, or set MUJOCO_GL=egl or osmesa"
        )
    return backend
