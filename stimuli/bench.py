"""``synergy bench render``: frames per second of the puppet renderer against a naive scene.

Both renderers draw the same capsules (same tessellation, colours, lights, floor,
anti-aliasing and camera) of the same walkers, side by side in one run:

- ours (``stimuli.render.AvatarRenderer``): one merged mesh for the whole crowd, one
  draw call, vertices of all capsules from one broadcast expression, uploaded in
  place, colour-only read-back, and (``--shading lambert``, the default) the lean
  diffuse shader instead of pyrender's PBR shader;
- naive: the straightforward scene with pyrender's defaults, one pyrender node per
  limb, the scene rebuilt every frame (``pyrender.Mesh.from_trimesh`` per limb, new
  ``Scene``), pyrender's PBR shader and its colour-and-depth read-back.

Each configuration is timed ``repeats`` times over ``frames`` frames after one warm-up
frame; the median frame rate and the median CPU time per frame are reported.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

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
from synergy_core.config import option

SIZES = ((640, 480), (1280, 720))
AVATARS = (1, 16)


def crowd_of(walker: Figures, n: int, spacing_m: float = 1.0) -> Figures:
    """``n`` copies of a walker on a square grid, each starting at another phase."""
    side = int(np.ceil(np.sqrt(n)))
    F = walker.n_frames
    copies = []
    for i in range(n):
        offset = np.array([(i % side) * spacing_m, 0.0, (i // side) * spacing_m])
        copies.append(np.roll(walker.positions[:, 0], shift=(7 * i) % F, axis=0) + offset)
    return Figures(np.stack(copies, axis=1), walker.parents, walker.names, walker.fps)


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


def register(sub) -> None:
    """Add ``synergy bench render``."""
    p = sub.add_parser(
        "render",
        help="frames per second of the puppet renderer vs a naive per-limb scene",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--frames", type=option(1, 10**5, integer=True),
                   default=10, help="frames per timed run (default 10)")  # fmt: skip
    p.add_argument("--repeats", type=option(1, 1000, integer=True),
                   default=3, help="timed runs per case (median)")  # fmt: skip
    p.add_argument(
        "--antialias", choices=("msaa", "none"), default="msaa", help="same for both renderers"
    )
    p.add_argument(
        "--shading", choices=("lambert", "pbr"), default="lambert", help="shader of ours"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_main)


def _main(args) -> int:
    result = run_benchmark(args.frames, args.repeats, args.antialias, args.shading)
    if args.json:
        print(json.dumps(result))
        return 0
    print(
        f"render benchmark ({result['platform']}, antialias {result['antialias']}, "
        f"shading {result['shading_ours']} vs pyrender's pbr, median of "
        f"{result['repeats']} x {result['frames']} frames)"
    )
    print(f"{'avatars':>8} {'size':>10} {'ours fps':>9} {'naive fps':>10} {'speedup':>8}")
    for key, ours in result["ours_fps"].items():
        n, size = key.split("_")
        naive = result["naive_fps"][key]
        print(f"{n:>8} {size:>10} {ours:>9.2f} {naive:>10.2f} {result['speedup_' + key]:>7.2f}x")
    return 0
