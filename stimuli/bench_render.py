"""The render benchmark itself (``synergy bench render``, :mod:`stimuli.bench`): the naive
renderer it compares against, and the timing of both, side by side in one run.

Kept apart from the command's parser so that ``synergy --help`` does not load the
renderer's modules.
"""

from __future__ import annotations

import time

import numpy as np

from stimuli.bench import crowd_of
from stimuli.camera import CameraRig
from stimuli.figures import Figures, load_figures
from stimuli.puppet import Puppet, bone_frames
from stimuli.render import (
    LIGHT_DIRECTION,
    AvatarRenderer,
    Look,
    figure_bounds,
    floor_mesh,
    rotation_towards,
)

SIZES = ((640, 480), (1280, 720))
AVATARS = (1, 16)


class NaiveRenderer:
    """One pyrender node per limb, the whole scene rebuilt every frame."""

    def __init__(self, puppet: Puppet, n_avatars, width, height, projection, look, bounds):
        import trimesh

        from stimuli.backend import offscreen_renderer, pyrender_module
        from stimuli.render import single_sample_framebuffer

        self._pyrender = pyrender = pyrender_module()
        self.puppet, self.n_avatars, self.look = puppet, n_avatars, look
        self.width, self.height = width, height
        self.projection, self.bounds = projection, bounds
        self._renderer = offscreen_renderer(width, height)
        self._materials = [
            pyrender.MetallicRoughnessMaterial(
                baseColorFactor=[*look.colours[i % len(look.colours)], 1.0],
                metallicFactor=0.0,
                roughnessFactor=0.8,
            )
            for i in range(n_avatars)
        ]
        self._lengths = None
        self._trimesh = trimesh
        self._limbs: list = []
        if look.antialias == "none":
            single_sample_framebuffer(self._renderer, self._new_scene(np.eye(4)))

    def _new_scene(self, camera_pose: np.ndarray):
        pyrender = self._pyrender
        scene = pyrender.Scene(
            bg_color=[*self.look.background, 1.0], ambient_light=[self.look.ambient] * 3
        )
        if self.look.floor:
            scene.add(floor_mesh(pyrender, self.bounds))
        light_pose = np.eye(4)
        light_pose[:3, :3] = rotation_towards(LIGHT_DIRECTION)
        scene.add(pyrender.DirectionalLight(intensity=self.look.light_intensity), pose=light_pose)
        scene.add(self.projection.pyrender_camera(self.width, self.height), pose=camera_pose)
        return scene

    def render(self, positions: np.ndarray, camera_pose: np.ndarray) -> np.ndarray:
        pyrender, trimesh, p = self._pyrender, self._trimesh, self.puppet
        if not self._limbs:  # one capsule mesh per limb, at the rest length
            d = positions[0, p.bone_child] - positions[0, p.bone_parent]
            for length, radius in zip(np.linalg.norm(d, axis=-1), p.radii, strict=True):
                self._limbs.append(
                    trimesh.creation.capsule(
                        height=float(length), radius=float(radius), count=[p.n_segments] * 2
                    )
                )
        scene = self._new_scene(camera_pose)
        for n in range(self.n_avatars):
            for b in range(p.n_bones):
                a = positions[n, p.bone_parent[b]]
                c = positions[n, p.bone_child[b]]
                d = c - a
                pose = np.eye(4)
                pose[:3, :3] = bone_frames(d / np.linalg.norm(d))
                pose[:3, 3] = (a + c) / 2.0
                mesh = pyrender.Mesh.from_trimesh(self._limbs[b], material=self._materials[n])
                mesh._bounds = self._limbs[b].bounds  # pyrender's own uses np.infty
                scene.add(mesh, pose=pose)
        color, _ = self._renderer.render(scene)
        return color

    def close(self) -> None:
        self._renderer.delete()


def time_renderer(kind: str, figures: Figures, width: int, height: int, look: Look,
                  frames: int, repeats: int) -> tuple[float, float]:  # fmt: skip
    """Median frames per second of renderer ``kind`` ("ours" or "naive"), and the median
    CPU time per frame in ms (``time.process_time``: this process's threads, the CPU
    rasteriser's included; steadier than the frame rate on a shared machine)."""
    rig = CameraRig("follow", viewpoint=30.0, elevation_deg=20.0)
    poses = rig.poses(figures.positions, figures.fps, width, height)
    puppet = Puppet.from_rest(
        figures.parents, figures.names, figures.positions[0, 0], look.segments
    )
    bounds = figure_bounds(figures.positions, float(puppet.radii.max()))
    if kind == "ours":
        renderer = AvatarRenderer(
            puppet, figures.n_avatars, width, height, rig.projection, look, bounds
        )
    else:
        renderer = NaiveRenderer(
            puppet, figures.n_avatars, width, height, rig.projection, look, bounds
        )
    try:
        renderer.render(figures.positions[0], poses[0])
        rates, cpu_ms = [], []
        for r in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            for k in range(frames):
                f = (1 + r * frames + k) % figures.n_frames
                renderer.render(figures.positions[f], poses[f])
            rates.append(frames / (time.perf_counter() - t0))
            cpu_ms.append((time.process_time() - c0) / frames * 1000.0)
    finally:
        renderer.close()
    return float(np.median(rates)), float(np.median(cpu_ms))


def run_benchmark(
    frames: int = 10, repeats: int = 3, antialias: str = "msaa", shading: str = "lambert"
) -> dict:
    """Frame rates of both renderers for 1 and 16 avatars at 640x480 and 1280x720."""
    from stimuli.backend import select_platform

    platform = select_platform()
    walker = load_figures("deepmimic:humanoid3d_walk")
    look = Look(antialias=antialias, shading=shading, ground="plain")  # the naive one's floor
    result: dict = {
        "platform": platform,
        "antialias": antialias,
        "shading_ours": shading,
        "frames": frames,
        "repeats": repeats,
        "ours_fps": {},
        "naive_fps": {},
        "ours_cpu_ms": {},
        "naive_cpu_ms": {},
    }
    for n in AVATARS:
        crowd = crowd_of(walker, n)
        for w, h in SIZES:
            key = f"{n}_{w}x{h}"
            for kind in ("ours", "naive"):
                fps, cpu = time_renderer(kind, crowd, w, h, look, frames, repeats)
                result[f"{kind}_fps"][key] = round(fps, 2)
                result[f"{kind}_cpu_ms"][key] = round(cpu, 1)
    for key in result["ours_fps"]:
        result[f"speedup_{key}"] = round(result["ours_fps"][key] / result["naive_fps"][key], 2)
    return result
