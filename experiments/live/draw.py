"""Drawing live walkers into a PsychoPy window: point-light dots and rendered avatars.

* :class:`FieldView`: a fixed orthographic camera that maps world joint positions to
  window coordinates in degrees of visual angle (DESIGN.md 7: a size s seen from
  distance d subtends ``2 atan(s / 2d)``; PsychoPy's monitor description, width and
  distance in cm and resolution in pixels, gives the conversion).
* :class:`PointLightDrawer`: the point-light dots of every walker (``stimuli``'s
  content: 13 or 15 markers, limited-lifetime dots, a mask) as one
  ``ElementArrayStim`` (one draw call; dot size in degrees).
* :class:`OffscreenAvatarDrawer`: ``stimuli.render.AvatarRenderer`` renders the crowd
  in its own (EGL or OSMesa) context, the image is uploaded to an ``ImageStim``.
  The window's GLX context is released around the render and made current again
  after (the sequence of ``shared/STACK.md``).
* :class:`DirectAvatarDrawer`: pyrender draws the same crowd mesh straight into the
  window's back buffer (its viewport and scissor limited to the field): no
  read-back and no upload.

PsychoPy and pyrender are imported when a drawer is built, never at import time.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import time

import numpy as np

from experiments.live.synthesis import LiveError


def _now_ms() -> float:
    return time.perf_counter() * 1e3


#: Largest elevation of the view, degrees (the camera must not look straight down).
MAX_ELEVATION_DEG = 80.0
#: Distance of a field's occlusion eye behind its camera, metres (lines of sight within
#: about 0.1 degree of parallel across a 2 m walker).
EYE_DISTANCE_M = 1000.0


def pixels_per_degree(win) -> float:
    """Window pixels per degree of visual angle at the screen centre (DESIGN.md 7)."""
    from psychopy.tools.monitorunittools import deg2pix

    mon = win.monitor
    if mon.getWidth() is None or mon.getDistance() is None:
        raise LiveError(
            "the window's monitor has no width or distance; set them (cm) so that sizes in "
            "degrees of visual angle can be drawn"
        )
    return float(deg2pix(1.0, mon))


class FieldView:
    """Fixed orthographic view of the walkers inside a rectangle of the window.

    Parameters
    ----------
    bounds : ndarray, shape (2, 3)
        Box (metres) the figures stay in during the trial (e.g. from a preview run).
    centre_deg : tuple of float
        Centre of the field in the window, degrees (x right, y up).
    size_deg : tuple of float
        Width and height of the field, degrees; the box is scaled to fit it.
    azimuth_deg, elevation_deg : float
        Viewing direction: azimuth 0 looks along -z (a walker heading +x walks to the
        right), elevation above the horizontal.
    """

    def __init__(self, bounds, centre_deg=(0.0, 0.0), size_deg=(16.0, 10.0),
                 azimuth_deg: float = 0.0, elevation_deg: float = 0.0):  # fmt: skip
        from stimuli.camera import look_at

        if not -MAX_ELEVATION_DEG <= elevation_deg <= MAX_ELEVATION_DEG:
            raise LiveError(f"elevation_deg must be within +-{MAX_ELEVATION_DEG}")
        if min(size_deg) <= 0:
            raise LiveError(f"size_deg must be positive, got {size_deg}")
        bounds = np.asarray(bounds, float)
        self.bounds = bounds
        self.centre_deg = np.asarray(centre_deg, float)
        self.size_deg = np.asarray(size_deg, float)
        centre = bounds.mean(axis=0)
        radius = float(np.linalg.norm(bounds[1] - bounds[0])) / 2.0 + 0.1
        az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
        direction = np.array(
            [math.sin(az) * math.cos(el), math.sin(el), math.cos(az) * math.cos(el)]
        )
        self.pose = look_at(centre + (radius + 2.0) * direction, centre)
        self.view = np.linalg.inv(self.pose)
        #: A camera position for occlusion: far back along the view axis, so that lines of
        #: sight are (nearly) parallel, as in this orthographic view.
        self.eye = self.pose[:3, 3] + EYE_DISTANCE_M * self.pose[:3, 2]
        corners = np.array(np.meshgrid(*bounds.T)).reshape(3, -1).T
        cam = corners @ self.view[:3, :3].T + self.view[:3, 3]
        half = np.abs(cam[:, :2]).max(axis=0)  # metres right/up from the view axis
        #: Degrees per metre, one scale for x and y (no distortion).
        self.scale = float(np.min(self.size_deg / 2.0 / np.maximum(half, 1e-6)))
        #: Half the visible height, metres (the orthographic lens of the avatar renderer).
        self.ymag = float(self.size_deg[1] / 2.0 / self.scale)
        self.depth = radius + 2.0

    def to_degrees(self, points: np.ndarray) -> np.ndarray:
        """Window positions (..., 2), degrees, of world points (..., 3) in metres."""
        cam = points @ self.view[:3, :3].T + self.view[:3, 3]
        return cam[..., :2] * self.scale + self.centre_deg


class PointLightDrawer:
    """Point-light dots of N walkers (and a mask) as one ElementArrayStim.

    Parameters
    ----------
    win : psychopy.visual.Window
    view : FieldView
    content : stimuli.framedots.FrameDots
        The dots of a frame: joint positions (N, J, 3) and content frame index -> world
        dots (K, 3), the content of ``stimuli.render.point_light_dots``; dots its
        occlusion hides are drawn fully transparent.
    n_walkers : int
    dot_deg : float
        Dot diameter, degrees of visual angle.
    colour : tuple of float
        RGB in PsychoPy's -1..1 space.
    frame_of : callable, optional
        The content frame index of the refresh being drawn (limited lifetimes and masks
        count content frames); default 0.
    """

    def __init__(self, win, view: FieldView, content, n_walkers: int, dot_deg: float = 0.25,
                 colour=(1.0, 1.0, 1.0), frame_of=lambda: 0):  # fmt: skip
        from psychopy import visual

        if not dot_deg > 0:
            raise LiveError(f"dot size must be positive degrees, got {dot_deg}")
        self.view, self.content, self.frame_of = view, content, frame_of
        self.hiding = False  # whether the last frame hid dots (their opacities are 0)
        self.dot_px = dot_deg * pixels_per_degree(win)
        n = content.n_dots(n_walkers)
        self.stim = visual.ElementArrayStim(
            win, units="deg", nElements=n, sizes=dot_deg, xys=np.zeros((n, 2)),
            elementTex=None, elementMask="circle", colors=colour, colorSpace="rgb",
        )  # fmt: skip

    def draw(self, positions: np.ndarray) -> tuple[float, float]:
        """Draw the dots of joint positions (N, J, 3); (drawing, upload) times, ms."""
        t0 = _now_ms()
        xys = self.view.to_degrees(self.content.positions(positions, self.frame_of()))
        hidden = np.isnan(xys[:, 0])  # dots the body hides (occlusion): transparent
        if self.hiding or hidden.any():
            self.stim.opacities = np.where(hidden, 0.0, 1.0)
            xys = np.where(hidden[:, None], 0.0, xys)
            self.hiding = bool(hidden.any())
        self.stim.xys = xys
        self.stim.draw()
        return _now_ms() - t0, 0.0

    def close(self) -> None:
        """Drop the dots' stimulus while its window is open: PsychoPy frees its GL
        textures when the stimulus is collected, which after the window has closed
        fails ("No GL context")."""
        self.stim = None


def _field_pixels(win, view: FieldView) -> tuple[int, int, int, int]:
    """Field rectangle in window pixels: left, bottom, width, height (GL convention)."""
    ppd = pixels_per_degree(win)
    w, h = (int(round(s * ppd)) for s in view.size_deg)
    W, H = win.size
    x0 = int(round(W / 2 + (view.centre_deg[0] - view.size_deg[0] / 2) * ppd))
    y0 = int(round(H / 2 + (view.centre_deg[1] - view.size_deg[1] / 2) * ppd))
    return x0, y0, max(w, 16), max(h, 16)


@contextlib.contextmanager
def window_released(win):
    """Release the window's GLX context for an offscreen render, then switch back.

    Inside, pyrender's own context (EGL or OSMesa) can be made current; on exit the
    EGL context is released too and PsychoPy's window made current again
    (``psychopy.visual.globalVars.currWindow`` is reset: PsychoPy caches it).
    """
    from psychopy.visual import globalVars
    from pyglet.gl import glx

    display = glx.glXGetCurrentDisplay()
    if display:
        glx.glXMakeContextCurrent(display, 0, 0, None)
    try:
        yield
    finally:
        release_offscreen_context()
        win.winHandle.switch_to()
        globalVars.currWindow = None
        win._setCurrent()


def release_offscreen_context() -> None:
    """Release an EGL context that pyrender left current on this thread.

    A PsychoPy window (GLX) cannot be created or drawn while an EGL context is current
    (``GLException: invalid operation``): call this before opening a window in a
    process that has rendered offscreen, and after each offscreen render.
    """
    if os.environ.get("PYOPENGL_PLATFORM") == "egl":
        from OpenGL import EGL

        egl_display = EGL.eglGetCurrentDisplay()
        if egl_display:
            EGL.eglMakeCurrent(
                egl_display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, EGL.EGL_NO_CONTEXT
            )


def _avatar_parts(view: FieldView, skeleton, rest: np.ndarray, look):
    """Puppet (bone lengths of ``rest`` (J, 3)), lens and bounds of both avatar drawers."""
    from stimuli.camera import Projection
    from stimuli.puppet import Puppet

    puppet = Puppet.from_rest(skeleton.parents, list(skeleton.names), rest, look.segments)
    lens = Projection(kind="orthographic", ymag=view.ymag, zfar=view.depth * 4 + 10.0)
    r = float(puppet.radii.max())
    return puppet, lens, view.bounds + np.array([[-r], [r]])


class OffscreenAvatarDrawer:
    """Avatars rendered offscreen by ``stimuli`` and uploaded to an ImageStim.

    Parameters
    ----------
    win : psychopy.visual.Window
    view : FieldView
    skeleton : Skeleton
    rest : ndarray, shape (N, J, 3)
        Joint positions at onset (bone lengths of the capsules).
    look : stimuli.render.Look
    """

    def __init__(self, win, view: FieldView, skeleton, rest: np.ndarray, look):
        from PIL import Image
        from psychopy import visual

        from stimuli.render import AvatarRenderer

        self.view = view
        x0, y0, w, h = _field_pixels(win, view)
        puppet, lens, bounds = _avatar_parts(view, skeleton, rest[0], look)
        self.win = win
        with window_released(win):
            self.renderer = AvatarRenderer(puppet, len(rest), w, h, lens, look, bounds)
        W, H = win.size  # pixel-exact: the image covers the field's pixels, no resampling
        self.stim = visual.ImageStim(
            win, image=Image.new("RGB", (w, h)), units="pix", size=(w, h),
            pos=(x0 + w / 2 - W / 2, y0 + h / 2 - H / 2), interpolate=False,
        )  # fmt: skip

    def draw(self, positions: np.ndarray) -> tuple[float, float]:
        """Render joint positions (N, J, 3), upload, draw; (render, upload + draw) times, ms."""
        from PIL import Image

        t0 = _now_ms()
        with window_released(self.win):
            image = self.renderer.render(positions, self.view.pose)
        t1 = _now_ms()
        self.stim.image = Image.fromarray(image)
        self.stim.draw()
        return t1 - t0, _now_ms() - t1

    def close(self) -> None:
        with window_released(self.win):
            self.renderer.close()


def _glx_current_context_fallback() -> None:
    """Let PyOpenGL find the window's GLX context when it is bound to EGL.

    PyOpenGL keeps per-context data (vertex array pointers) keyed by the current
    context, which its EGL platform looks up with ``eglGetCurrentContext``; with the
    window's GLX context current that is empty and every pointer call fails. The
    fallback answers the GLX context when no EGL context is current (once per process).
    """
    import OpenGL.platform as gl_platform
    from pyglet.gl import glx

    original = gl_platform.GetCurrentContext
    if getattr(original, "_glx_fallback", False):
        return

    def current():
        return original() or ctypes.cast(glx.glXGetCurrentContext(), ctypes.c_void_p).value or 0

    current._glx_fallback = True
    gl_platform.GetCurrentContext = current


class DirectAvatarDrawer:
    """Avatars drawn by pyrender straight into the window's back buffer.

    Same scene as :class:`OffscreenAvatarDrawer` (one mesh for the crowd, floor,
    directional light, lambert shading); pyrender's forward pass is pointed at the
    field's viewport with a scissor so its clear stays inside the field, and the GL
    state PsychoPy relies on is saved and restored around it.
    """

    def __init__(self, win, view: FieldView, skeleton, rest: np.ndarray, look):
        from stimuli.backend import pyrender_module
        from stimuli.render import LIGHT_DIRECTION, floor_mesh, rotation_towards, use_lambert_shader

        pyrender = pyrender_module()
        _glx_current_context_fallback()
        self.win, self.view = win, view
        self.rect = _field_pixels(win, view)
        x0, y0, w, h = self.rect
        puppet, lens, bounds = _avatar_parts(view, skeleton, rest[0], look)
        self.puppet, n = puppet, len(rest)
        n_verts = n * puppet.n_bones * len(puppet.template[0])
        rgb = np.array([look.colours[i % len(look.colours)] for i in range(n)], np.float32)
        colours = np.ones((n, n_verts // n, 4), np.float32)
        colours[..., :3] = rgb[:, None, :]
        self._buffer = np.zeros((n_verts, 10), np.float32)  # position, normal, colour
        self._buffer[:, 6:] = colours.reshape(-1, 4)
        verts, normals = puppet.vertices(rest)
        material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=0.8
        )
        self._primitive = pyrender.Primitive(
            positions=verts.astype(np.float32), normals=normals.astype(np.float32),
            color_0=self._buffer[:, 6:], indices=puppet.faces(n), material=material,
        )  # fmt: skip
        mesh = pyrender.Mesh([self._primitive])
        mesh._bounds = np.asarray(bounds, float)  # pyrender 0.1.45 uses np.infty otherwise
        self.scene = pyrender.Scene(
            bg_color=[*look.background, 1.0], ambient_light=[look.ambient] * 3
        )
        self.scene.add(mesh)
        if look.floor:
            self.scene.add(floor_mesh(pyrender, bounds))
        light = np.eye(4)
        light[:3, :3] = rotation_towards(LIGHT_DIRECTION)
        self.scene.add(pyrender.DirectionalLight(intensity=look.light_intensity), pose=light)
        self.scene.add(lens.pyrender_camera(w, h), pose=view.pose)

        class FieldRenderer(pyrender.Renderer):
            def _configure_forward_pass_viewport(inner, flags):
                super()._configure_forward_pass_viewport(flags)
                from OpenGL.GL import glViewport

                glViewport(x0, y0, w, h)

        self.renderer = FieldRenderer(w, h)
        if look.shading == "lambert":
            use_lambert_shader(_Wrapped(self.renderer))
        self._first = True

    def draw(self, positions: np.ndarray) -> tuple[float, float]:
        """Draw joint positions (N, J, 3) into the window's field; (drawing, 0) ms: the
        vertex upload is part of the drawing."""
        from OpenGL import GL

        t0 = _now_ms()
        verts, normals = self.puppet.vertices(positions)
        self._buffer[:, 0:3] = verts
        self._buffer[:, 3:6] = normals
        x0, y0, w, h = self.rect
        GL.glPushAttrib(GL.GL_ALL_ATTRIB_BITS)
        GL.glEnable(GL.GL_SCISSOR_TEST)
        GL.glScissor(x0, y0, w, h)
        try:
            if self._first:  # pyrender builds the buffers from the primitive's attributes
                self._primitive.positions = self._buffer[:, 0:3]
                self._primitive.normals = self._buffer[:, 3:6]
                self._first = False
            else:
                GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self._primitive._buffers[0])
                GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, self._buffer.nbytes, self._buffer)
            self.renderer.render(self.scene, 0)
        finally:
            GL.glUseProgram(0)
            GL.glBindVertexArray(0)
            GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)
            GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, 0)
            GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
            GL.glActiveTexture(GL.GL_TEXTURE0)
            GL.glBindTexture(GL.GL_TEXTURE_2D, 0)
            GL.glPopAttrib()
        return _now_ms() - t0, 0.0

    def close(self) -> None:
        self.renderer.delete()


class _Wrapped:
    """What ``stimuli.render.use_lambert_shader`` expects: an object with ``_renderer``."""

    def __init__(self, renderer):
        self._renderer = renderer
