"""Render figures to frames: shaded puppets (pyrender) or point-light dots (numpy).

The avatar renderer draws the whole crowd as ONE mesh primitive with per-vertex
colours, so a frame costs one draw call (plus the floor) whatever the number of
avatars, and the only per-frame Python work is one broadcast expression for all
body vertices (the smooth skinned body of ``stimuli.skin`` or the capsules of
``stimuli.puppet``) and one buffer upload. The scene around them (``stimuli.scene``):
a checkerboard ground that moves with a treadmill's belt, and a scenario's columns,
goals and corridors, one draw call each.

Point-light frames are drawn in numpy: the walker's markers (or limited-lifetime dots
on its limbs, ``stimuli.lifetime``) plus mask dots (``stimuli.masks``), all projected
with the same camera. :func:`point_light_dots` gives those 3-D dots for any frames, so
a live presentation draws the same dots each frame as the offline renderer.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from stimuli.camera import CameraRig, project
from stimuli.figures import Figures
from stimuli.lifetime import LimitedLifetime
from stimuli.look import BODIES, GROUNDS, LIGHT_DIRECTION, MODES, PALETTE, Look, RenderError
from stimuli.masks import Mask
from stimuli.pointlight import apply_condition, draw_dots, invert, invert_about
from stimuli.puppet import Puppet
from stimuli.scene import Layout, ground_mesh, layout_mesh
from stimuli.skin import SkinError, SmoothBody

__all__ = ["BODIES", "GROUNDS", "LIGHT_DIRECTION", "MODES", "PALETTE", "AvatarRenderer", "Look",
           "RenderError", "point_light_dots", "point_light_markers", "render_frames"]  # fmt: skip

class AvatarRenderer:
    """Offscreen renderer of a crowd of puppets sharing one rig.

    Parameters
    ----------
    puppet : Puppet
    n_avatars : int
    width, height : int
        Output size in pixels.
    projection : Projection
        Camera lens (orthographic lenses with their ``ymag`` set).
    look : Look
    bounds : ndarray, shape (2, 3)
        Box (min, max corners, metres) that holds the figures in every frame; the floor
        spans it plus a margin, and the shadow camera is fitted to it.
    layout : Layout, optional
        Columns, goals and corridors to draw (``stimuli.scene``).
    """

    def __init__(self, puppet, n_avatars, width, height, projection, look, bounds, layout=None):
        from stimuli.backend import offscreen_renderer, pyrender_module

        pyrender = pyrender_module()
        self.puppet, self.n_avatars, self.look = puppet, n_avatars, look
        self.width, self.height = width, height
        s = look.supersample
        self._renderer = offscreen_renderer(width * s, height * s)
        if look.shading == "lambert":
            use_lambert_shader(self._renderer)
        colour_only_readback(self._renderer)
        self._scene = pyrender.Scene(
            bg_color=[*look.background, 1.0], ambient_light=[look.ambient] * 3
        )
        n_verts = n_avatars * puppet.n_vertices
        colours = np.ones((n_avatars, n_verts // n_avatars, 4), np.float32)
        rgb = np.array([look.colours[i % len(look.colours)] for i in range(n_avatars)])
        colours[..., :3] = rgb[:, None, :]
        colours = colours.reshape(-1, 4)
        # Interleaved vertex buffer in pyrender's layout: position, normal, colour.
        self._buffer = np.zeros((n_verts, 10), np.float32)
        self._buffer[:, 6:] = colours
        material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=0.8
        )
        self._primitive = pyrender.Primitive(
            positions=np.zeros((n_verts, 3), np.float32),
            normals=np.tile(np.float32([0, 1, 0]), (n_verts, 1)),
            color_0=colours,
            indices=puppet.faces(n_avatars),
            material=material,
        )
        crowd = pyrender.Mesh([self._primitive])
        # pyrender 0.1.45 computes mesh bounds with np.infty (gone in NumPy 2): give them.
        crowd._bounds = np.asarray(bounds, float)
        self._scene.add(crowd)
        self._ground_nodes = []
        if look.floor and look.ground == "plain":
            self._scene.add(floor_mesh(pyrender, bounds))
        elif look.floor:
            grid = ground_mesh(pyrender, bounds, GRID_TILE_M)
            self._ground_nodes.append((self._scene.add(grid), 2.0 * GRID_TILE_M))
        things = None if layout is None else layout_mesh(pyrender, layout, look.colours)
        if things is not None:
            self._ground_nodes.append((self._scene.add(things), None))
        light_pose = np.eye(4)
        light_pose[:3, :3] = rotation_towards(LIGHT_DIRECTION)
        self._scene.add(pyrender.DirectionalLight(intensity=look.light_intensity), pose=light_pose)
        self._camera_node = self._scene.add(
            projection.pyrender_camera(width, height), pose=np.eye(4)
        )
        self._flags = pyrender.RenderFlags.SHADOWS_DIRECTIONAL if look.shadows else 0
        if look.antialias == "none":
            single_sample_framebuffer(self._renderer, self._scene)

    def render(
        self, positions: np.ndarray, camera_pose: np.ndarray, belt: np.ndarray | None = None
    ) -> np.ndarray:
        """One frame.

        Parameters
        ----------
        positions : ndarray, shape (N, J, 3)
            Joint positions of every avatar, metres.
        camera_pose : ndarray, shape (4, 4)
            Camera-to-world transform.
        belt : ndarray, shape (3,), optional
            Offset of the ground and what stands on it (treadmill), metres.

        Returns
        -------
        ndarray, shape (height, width, 3), uint8
        """
        if belt is not None:
            for node, period in self._ground_nodes:
                pose = np.eye(4)
                pose[:3, 3] = belt if period is None else np.mod(belt, period)
                self._scene.set_pose(node, pose)
        verts, normals = self.puppet.vertices(positions)
        self._buffer[:, 0:3] = verts
        self._buffer[:, 3:6] = normals
        self._upload()
        self._scene.set_pose(self._camera_node, camera_pose)
        color, _ = self._renderer.render(self._scene, flags=self._flags)
        return _downsample(color, self.look.supersample)

    def _upload(self) -> None:
        """Send the vertex buffer to the GPU.

        Until pyrender has created the buffers (first render) the data goes through
        the primitive's attributes; afterwards each frame overwrites the existing
        vertex buffer in place with ``glBufferSubData`` instead of rebuilding the mesh.
        It relies on pyrender 0.1.45's ``Primitive._buffers`` (vertex buffer first,
        interleaved as above).
        """
        prim = self._primitive
        if not prim._in_context():
            prim.positions = self._buffer[:, 0:3]
            prim.normals = self._buffer[:, 3:6]
            return
        from OpenGL.GL import GL_ARRAY_BUFFER, glBindBuffer, glBufferSubData

        self._renderer._platform.make_current()
        glBindBuffer(GL_ARRAY_BUFFER, prim._buffers[0])
        glBufferSubData(GL_ARRAY_BUFFER, 0, self._buffer.nbytes, self._buffer)
        glBindBuffer(GL_ARRAY_BUFFER, 0)

    def close(self) -> None:
        self._renderer.delete()

    def __enter__(self) -> AvatarRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


SHADER_DIR = Path(__file__).parent / "shaders"
#: Tile size of the checkerboard ground, metres.
GRID_TILE_M = 1.0


def use_lambert_shader(renderer) -> None:
    """Make a pyrender ``OffscreenRenderer`` shade meshes with ``stimuli/shaders/lambert.*``.

    pyrender looks its programs up by file name in a ``ShaderProgramCache``; this cache
    answers the forward-pass request (``mesh.vert``/``mesh.frag``) with the lean shader
    and leaves every other program (shadow depth passes) to pyrender's files.
    """
    from pyrender.shader_program import ShaderProgramCache

    class LambertCache(ShaderProgramCache):
        def get_program(self, vertex_shader, fragment_shader, geometry_shader=None,
                        defines=None):  # fmt: skip
            if (vertex_shader, fragment_shader) == ("mesh.vert", "mesh.frag"):
                vertex_shader = str(SHADER_DIR / "lambert.vert")
                fragment_shader = str(SHADER_DIR / "lambert.frag")
            return super().get_program(vertex_shader, fragment_shader, geometry_shader, defines)

    renderer._renderer._program_cache = LambertCache()


def colour_only_readback(renderer) -> None:
    """Make a pyrender ``OffscreenRenderer`` read back the colour image only.

    pyrender 0.1.45 also reads the depth buffer every frame and converts it to metres
    in numpy (about 30 ms per frame at 1280x720); stimuli never use it, so the read
    is replaced by a colour-only one and ``render`` returns ``(colour, None)``.
    """
    from OpenGL.GL import (
        GL_COLOR_BUFFER_BIT,
        GL_DRAW_FRAMEBUFFER,
        GL_LINEAR,
        GL_READ_FRAMEBUFFER,
        GL_RGB,
        GL_UNSIGNED_BYTE,
        glBindFramebuffer,
        glBlitFramebuffer,
        glReadPixels,
    )

    inner = renderer._renderer

    def read_colour(scene, flags):
        w, h = inner._main_fb_dims
        glBindFramebuffer(GL_READ_FRAMEBUFFER, inner._main_fb_ms)
        glBindFramebuffer(GL_DRAW_FRAMEBUFFER, inner._main_fb)
        glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL_COLOR_BUFFER_BIT, GL_LINEAR)
        glBindFramebuffer(GL_READ_FRAMEBUFFER, inner._main_fb)
        buf = glReadPixels(0, 0, w, h, GL_RGB, GL_UNSIGNED_BYTE)
        colour = np.frombuffer(buf, dtype=np.uint8).reshape(h, w, 3)
        return np.ascontiguousarray(colour[::-1]), None

    inner._read_main_framebuffer = read_colour


def single_sample_framebuffer(renderer, scene) -> None:
    """Turn off the 4x multisampling of a pyrender ``OffscreenRenderer``.

    pyrender 0.1.45 always renders into a 4-sample framebuffer; after one render has
    created it, its two renderbuffers are re-allocated with 0 samples (a plain buffer).
    """
    from OpenGL.GL import (
        GL_DEPTH_COMPONENT24,
        GL_RENDERBUFFER,
        GL_RGBA,
        glBindRenderbuffer,
        glRenderbufferStorageMultisample,
    )

    renderer.render(scene)
    inner = renderer._renderer
    renderer._platform.make_current()
    w, h = inner._main_fb_dims
    for buffer, fmt in ((inner._main_cb_ms, GL_RGBA), (inner._main_db_ms, GL_DEPTH_COMPONENT24)):
        glBindRenderbuffer(GL_RENDERBUFFER, buffer)
        glRenderbufferStorageMultisample(GL_RENDERBUFFER, 0, fmt, w, h)
    glBindRenderbuffer(GL_RENDERBUFFER, 0)
    renderer._platform.make_uncurrent()


def rotation_towards(direction: np.ndarray) -> np.ndarray:
    """Rotation whose -z axis points along ``direction`` (pyrender lights shine along -z)."""
    back = -direction / np.linalg.norm(direction)
    right = np.cross([0.0, 1.0, 0.0], back)
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(back, right), back], axis=1)


def floor_mesh(pyrender, bounds: np.ndarray, margin_m: float = 25.0):
    """A grey floor quad at y = 0 under ``bounds`` (2, 3) plus ``margin_m`` on each side."""
    (x0, _, z0), (x1, _, z1) = bounds[0] - margin_m, bounds[1] + margin_m
    positions = np.array([[x0, 0, z0], [x0, 0, z1], [x1, 0, z1], [x1, 0, z0]], np.float32)
    normals = np.tile(np.float32([0, 1, 0]), (4, 1))
    material = pyrender.MetallicRoughnessMaterial(
        baseColorFactor=[0.78, 0.78, 0.76, 1.0], metallicFactor=0.0, roughnessFactor=1.0
    )
    prim = pyrender.Primitive(
        positions=positions,
        normals=normals,
        indices=np.array([[0, 1, 2], [0, 2, 3]], np.uint32),
        material=material,
    )
    mesh = pyrender.Mesh([prim])
    mesh._bounds = np.array([[x0, 0.0, z0], [x1, 0.0, z1]])
    return mesh


def _downsample(image: np.ndarray, factor: int) -> np.ndarray:
    """Average ``factor`` x ``factor`` pixel blocks (supersampling anti-aliasing)."""
    if factor == 1:
        return np.ascontiguousarray(image[..., :3])
    H, W = image.shape[0] // factor, image.shape[1] // factor
    blocks = image[..., :3].reshape(H, factor, W, factor, 3).astype(np.float32)
    return np.round(blocks.mean(axis=(1, 3))).astype(np.uint8)


def figure_bounds(positions: np.ndarray, radius_m: float) -> np.ndarray:
    """Box (2, 3) around all joint positions (..., 3), grown by the capsule radius."""
    flat = positions.reshape(-1, 3)
    return np.stack([flat.min(axis=0) - radius_m, flat.max(axis=0) + radius_m])


def point_light_markers(figures: Figures, labels: tuple[str, ...] | None = None) -> np.ndarray:
    """Point-light marker trajectories (F, N, M, 3) of the standard marker set.

    Markers (head, shoulders, elbows, wrists, hips, knees, ankles; neck and pelvis of the
    15-marker set when ``labels`` name them) come from
    :func:`synergy_core.body.markers.point_light_selection`, mapped to the rig by name
    rules; ``labels`` keeps a subset, in the set's order.
    """
    from synergy_core.body.markers import MarkerError, point_light_selection

    try:
        selection = point_light_selection(figures.skeleton(), labels)
    except MarkerError as err:
        raise RenderError(str(err)) from None
    return selection.positions(figures.positions)


def point_light_dots(
    figures: Figures,
    look: Look,
    seed: int = 0,
    period_s: float | None = None,
    frames: np.ndarray | None = None,
    eyes: np.ndarray | None = None,
) -> np.ndarray:
    """World positions of every dot of a point-light display (walkers and mask).

    The one implementation of the point-light content, used by :func:`render_frames`
    and by live presentations (which project the dots with the same
    :func:`stimuli.camera.project` and draw them with an ``ElementArrayStim``).

    Parameters
    ----------
    figures : Figures
    look : Look
        ``markers``, ``condition``, ``lifetime_frames``/``n_dots``, ``mask``/``mask_dots``.
    seed : int
        Seed of scrambling, lifetimes and mask.
    period_s : float, optional
        Gait period for phase scrambling.
    frames : ndarray of int, optional
        Frames to return (default all).
    eyes : ndarray, shape (len(frames), 3), optional
        Camera positions, for ``look.occlusion`` (marker dots behind the body are NaN).

    Returns
    -------
    ndarray, shape (len(frames), K, 3)
        Walker dots first (markers, or limited-lifetime dots, walker by walker), then
        the mask's dots.
    """
    from synergy_core.body.markers import point_light_selection

    frames = np.arange(figures.n_frames) if frames is None else np.asarray(frames)
    rng = np.random.default_rng(seed)
    raw = point_light_markers(figures, look.markers)
    markers = apply_condition(raw, look.condition, rng, figures.fps, period_s)
    if look.lifetime_frames is None:
        dots = markers[frames]
        if look.occlusion and eyes is not None:
            from stimuli.occlusion import body_capsules, occluded

            on = point_light_selection(figures.skeleton(), look.markers).joints
            bones, radii = body_capsules(figures)
            joints = figures.positions[frames]
            if look.condition == "inverted":  # the body stands on its head with its dots
                joints = invert_about(joints, raw[..., 1].mean(axis=(0, 2)))
            hide = occluded(dots, joints, on, bones, radii, eyes)
            dots = np.where(hide[..., None], np.nan, dots)
    else:
        labels = point_light_selection(figures.skeleton(), look.markers).labels
        life = LimitedLifetime(look.n_dots, look.lifetime_frames, seed)
        dots = life.positions(markers[frames], labels, frames)
    dots = dots.reshape(len(frames), -1, 3)
    if look.mask is None:
        return dots
    mask = Mask(look.mask, look.mask_dots, seed, look.mask_scale)
    return np.concatenate([dots, mask.positions(raw, figures.fps, frames)], axis=1)


def render_frames(
    figures: Figures,
    rig: CameraRig,
    width: int,
    height: int,
    look: Look,
    seed: int = 0,
    period_s: float | None = None,
    layout: Layout | None = None,
    belt: np.ndarray | None = None,
) -> Iterator[np.ndarray]:
    """Frames of a clip, one (height, width, 3) uint8 image per frame of ``figures``.

    Parameters
    ----------
    figures : Figures
    rig : CameraRig
        Camera motion; its poses are computed from the unmodified joint positions,
        so every condition of a stimulus set is framed identically.
    width, height : int
    look : Look
    seed : int
        Seed of the random scrambling (point-light ``spatial`` and ``phase``), of the
        limited-lifetime dots and of the mask.
    period_s : float, optional
        Gait-cycle period for phase scrambling; estimated from the dots if omitted.
    layout : Layout, optional
        A scenario's columns, goals and corridors (avatar mode).
    belt : ndarray, shape (F, 3), optional
        Ground offset per frame of a treadmill (:func:`stimuli.placement.treadmill`).
    """
    if width < 16 or height < 16:
        raise RenderError(f"image size {width}x{height} is too small (at least 16x16)")
    poses = rig.poses(figures.positions, figures.fps, width, height)
    lens = rig.lens(figures.positions, figures.fps, width, height)
    if look.mode == "pointlight":
        dots = point_light_dots(figures, look, seed, period_s, eyes=poses[:, :3, 3])
        pixels = project(dots, poses, lens, width, height)
        level = (look.dot_level,) * 3
        for f in range(figures.n_frames):
            yield draw_dots(pixels[f], width, height, look.dot_radius_px, level)
        return
    positions = invert(figures.positions) if look.condition == "inverted" else figures.positions
    body = avatar_body(figures, look)
    with AvatarRenderer(
        body,
        figures.n_avatars,
        width,
        height,
        lens,
        look,
        figure_bounds(positions, body.max_radius),
        layout,
    ) as renderer:
        for f in range(figures.n_frames):
            yield renderer.render(positions[f], poses[f], None if belt is None else belt[f])


def avatar_body(figures: Figures, look: Look) -> SmoothBody | Puppet:
    """The body mesh of ``look.body`` for the figures' rig (rest posture: first frame)."""
    rest = figures.positions[0, 0]
    if look.body == "capsules":
        return Puppet.from_rest(figures.parents, figures.names, rest, look.segments)
    try:
        return SmoothBody.from_rest(figures.parents, figures.names, rest, look.segments)
    except SkinError as err:
        raise RenderError(f"{err}") from None
