"""Cameras: projection (perspective or orthographic), rigs (fixed, orbit, follow), pixels.

Conventions are pyrender's (OpenGL): a camera pose is the camera-to-world transform
(4, 4), the camera looks along its local -z with +y up. Pixel coordinates have their
origin at the top-left corner of the image, x to the right, y down; pixel (col, row)
covers ``[col, col + 1) x [row, row + 1)``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from synergy_core.errors import SynergyError

#: Distance (m) kept around every joint by ``fit`` framing (the body's thickness).
FIT_PAD_M = 0.12


class CameraError(SynergyError, ValueError):
    """A camera is set up with impossible parameters."""


@dataclass(frozen=True)
class Projection:
    """Lens of a camera.

    Parameters
    ----------
    kind : {"perspective", "orthographic"}
    yfov : float
        Vertical field of view in radians (perspective).
    ymag : float or None
        Half the visible height in metres (orthographic); the width follows the aspect.
        None: fitted to the figures by :meth:`CameraRig.lens`.
    znear, zfar : float
        Clipping distances in metres.
    """

    kind: str = "perspective"
    yfov: float = np.deg2rad(40.0)
    ymag: float | None = None
    znear: float = 0.05
    zfar: float = 200.0

    def __post_init__(self) -> None:
        if self.kind not in ("perspective", "orthographic"):
            raise CameraError(
                f"projection kind must be 'perspective' or 'orthographic', got {self.kind!r}"
            )
        bad_ymag = self.ymag is not None and self.ymag <= 0
        if not 0 < self.yfov < np.pi or bad_ymag or not 0 < self.znear < self.zfar:
            raise CameraError(
                f"need 0 < yfov < pi, ymag > 0, 0 < znear < zfar (got yfov={self.yfov}, "
                f"ymag={self.ymag}, znear={self.znear}, zfar={self.zfar})"
            )

    def matrix(self, width: int, height: int) -> np.ndarray:
        """OpenGL projection matrix (4, 4), identical to pyrender's for the same lens."""
        aspect = width / height
        n, f = self.znear, self.zfar
        if self.kind == "orthographic" and self.ymag is None:
            raise CameraError("orthographic projection without ymag: fit it with CameraRig.lens")
        P = np.zeros((4, 4))
        if self.kind == "perspective":
            t = np.tan(self.yfov / 2.0)
            P[0, 0] = 1.0 / (aspect * t)
            P[1, 1] = 1.0 / t
            P[2, 2] = (f + n) / (n - f)
            P[2, 3] = 2.0 * f * n / (n - f)
            P[3, 2] = -1.0
        else:
            P[0, 0] = 1.0 / (self.ymag * aspect)
            P[1, 1] = 1.0 / self.ymag
            P[2, 2] = 2.0 / (n - f)
            P[2, 3] = (f + n) / (n - f)
            P[3, 3] = 1.0
        return P

    def pyrender_camera(self, width: int, height: int):
        """The matching pyrender camera node object."""
        from stimuli.backend import pyrender_module

        pyrender = pyrender_module()
        if self.kind == "perspective":
            return pyrender.PerspectiveCamera(
                yfov=self.yfov, znear=self.znear, zfar=self.zfar, aspectRatio=width / height
            )
        return pyrender.OrthographicCamera(
            xmag=self.ymag * width / height, ymag=self.ymag, znear=self.znear, zfar=self.zfar
        )


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """Camera-to-world poses looking from ``eye`` to ``target``.

    Parameters
    ----------
    eye, target : ndarray, shape (..., 3)
        Camera position and the point it looks at, metres.
    up : ndarray, shape (3,), optional
        World up, default +y.

    Returns
    -------
    ndarray, shape (..., 4, 4)
    """
    eye = np.asarray(eye, float)
    target = np.asarray(target, float)
    up = np.array([0.0, 1.0, 0.0]) if up is None else np.asarray(up, float)
    back = eye - target
    norm = np.linalg.norm(back, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise CameraError("camera eye and target coincide")
    back = back / norm
    right = np.cross(up, back)
    rn = np.linalg.norm(right, axis=-1, keepdims=True)
    if np.any(rn < 1e-9):
        raise CameraError("camera looks straight along the up direction; tilt it")
    right = right / rn
    true_up = np.cross(back, right)
    shape = np.broadcast_shapes(eye.shape, target.shape)[:-1]
    pose = np.zeros(shape + (4, 4))
    pose[..., :3, 0] = right
    pose[..., :3, 1] = true_up
    pose[..., :3, 2] = back
    pose[..., :3, 3] = eye
    pose[..., 3, 3] = 1.0
    return pose


@dataclass(frozen=True)
class Camera:
    """One camera for one frame: lens, pose and image size.

    Parameters
    ----------
    projection : Projection
    pose : ndarray, shape (4, 4)
        Camera-to-world transform.
    width, height : int
        Image size in pixels.
    """

    projection: Projection
    pose: np.ndarray
    width: int
    height: int

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates of world points.

        Parameters
        ----------
        points : ndarray, shape (..., 3)
            World positions, metres.

        Returns
        -------
        ndarray, shape (..., 2)
            (x, y) in pixels from the top-left corner; NaN for points behind the camera.
        """
        return project(points, self.pose, self.projection, self.width, self.height)


def project(
    points: np.ndarray, poses: np.ndarray, projection: Projection, width: int, height: int
) -> np.ndarray:
    """Vectorised projection of world points to pixels with per-frame camera poses.

    Parameters
    ----------
    points : ndarray, shape (..., 3)
    poses : ndarray, shape (4, 4) or (F, 4, 4)
        Camera-to-world transforms; with F poses, ``points`` has F as its first axis.
    projection : Projection
    width, height : int

    Returns
    -------
    ndarray, shape (..., 2)
        Pixel coordinates (x right, y down); NaN behind a perspective camera.
    """
    points = np.asarray(points, float)
    poses = np.asarray(poses, float)
    view = np.linalg.inv(poses)
    P = projection.matrix(width, height)
    M = P @ view  # (4, 4) or (F, 4, 4)
    homo = np.concatenate([points, np.ones(points.shape[:-1] + (1,))], axis=-1)
    if M.ndim == 3:
        extra = points.ndim - 2
        M = M.reshape(M.shape[:1] + (1,) * extra + (4, 4))
    clip = np.einsum("...ab,...b->...a", M, homo)
    w = clip[..., 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc = clip[..., :2] / w[..., None]
    ndc[w <= 0] = np.nan
    px = np.empty_like(ndc)
    px[..., 0] = (ndc[..., 0] + 1.0) * 0.5 * width
    px[..., 1] = (1.0 - ndc[..., 1]) * 0.5 * height
    return px


# -- rigs: camera poses for a whole clip ---------------------------------------------


def heading_of(positions: np.ndarray) -> float:
    """Mean walking direction in the floor plane, radians from +z towards +x.

    Parameters
    ----------
    positions : ndarray, shape (F, N, J, 3)
        Joint positions; joint 0 is each avatar's root.

    Returns
    -------
    float
        atan2(dx, dz) of the crowd's mean root displacement; 0 (walking along +z)
        when the crowd moves less than 0.2 m.
    """
    roots = positions[:, :, 0, :].mean(axis=1)
    d = roots[-1] - roots[0]
    if np.hypot(d[0], d[2]) < 0.2:
        return 0.0
    return float(np.arctan2(d[0], d[2]))


#: Named viewpoints: azimuth from the walkers' facing direction, degrees (0 = from the front).
VIEWPOINTS = {"front": 0.0, "oblique": 45.0, "side": 90.0, "back": 180.0}


def azimuth_of(viewpoint: str | float) -> float:
    """Azimuth in degrees of a viewpoint name or number."""
    if isinstance(viewpoint, int | float):
        return float(viewpoint)
    try:
        return VIEWPOINTS[viewpoint]
    except KeyError:
        names = ", ".join(VIEWPOINTS)
        raise CameraError(
            f"unknown viewpoint {viewpoint!r}; use one of {names} or degrees"
        ) from None


@dataclass(frozen=True)
class CameraRig:
    """How the camera moves over a clip.

    Parameters
    ----------
    kind : {"fixed", "orbit", "follow"}
        ``fixed``: one pose framing every frame of the clip; ``orbit``: circles the
        clip's centre once per ``orbit_period_s``; ``follow``: keeps the crowd's
        centre (mean root position, low-pass filtered) in view at a fixed offset.
    viewpoint : str or float
        Azimuth relative to the walking direction (see ``VIEWPOINTS``), degrees.
    elevation_deg : float
        Camera elevation above the horizontal, degrees.
    distance : float or None
        Distance from the target in metres; None frames the figures automatically.
    orbit_period_s : float
        Seconds per revolution of the orbit.
    follow_smoothing_s : float
        Time constant of the follow camera's low-pass filter, seconds.
    projection : Projection
    framing : {"sphere", "fit"}
        How an automatic ``distance`` (None) is chosen: ``sphere``: a sphere holding
        every joint fits the smaller field of view; ``fit``: the nearest distance at
        which every joint of every avatar projects inside the picture with a margin of
        ``margin`` of each side (for ``fixed`` and ``follow``; ``orbit`` keeps the sphere),
        so a crowd fills the picture's width or height.
    margin : float
        Fraction of the picture kept free on each side by ``fit`` framing (beyond
        ``FIT_PAD_M`` around every joint).
    """

    kind: str = "fixed"
    viewpoint: str | float = "oblique"
    elevation_deg: float = 10.0
    distance: float | None = None
    orbit_period_s: float = 10.0
    follow_smoothing_s: float = 0.5
    projection: Projection = Projection()
    framing: str = "sphere"
    margin: float = 0.04

    def __post_init__(self) -> None:
        if self.kind not in ("fixed", "orbit", "follow"):
            raise CameraError(f"camera kind must be fixed, orbit or follow, got {self.kind!r}")
        azimuth_of(self.viewpoint)
        if not -89.0 < self.elevation_deg < 89.0:
            raise CameraError(f"elevation_deg must be within (-89, 89), got {self.elevation_deg}")
        if self.distance is not None and self.distance <= 0:
            raise CameraError(f"camera distance must be positive, got {self.distance}")
        if self.orbit_period_s <= 0 or self.follow_smoothing_s < 0:
            raise CameraError("orbit_period_s must be > 0 and follow_smoothing_s >= 0")
        if self.framing not in ("sphere", "fit") or not 0 <= self.margin < 0.5:
            raise CameraError(
                f"framing must be 'sphere' or 'fit' and margin in [0, 0.5), got "
                f"{self.framing!r}, {self.margin}"
            )

    def poses(self, positions: np.ndarray, fps: float, width: int, height: int) -> np.ndarray:
        """Camera poses for every frame.

        Parameters
        ----------
        positions : ndarray, shape (F, N, J, 3)
            Joint positions of all avatars, metres.
        fps : float
            Frame rate, Hz.
        width, height : int
            Image size (the automatic framing depends on the aspect ratio).

        Returns
        -------
        ndarray, shape (F, 4, 4)
        """
        centre, radius = self._target(positions, fps)
        direction = self._directions(positions, fps)
        distance = self.distance or self._framing_distance(radius, width, height)
        if self.distance is None and self._fits():
            fit = self._fit_distance(positions, centre, direction, distance, width, height)
            centre = centre + self._recentring(positions, centre, direction, fit, width, height)
            distance = self._fit_distance(positions, centre, direction, 1.5 * distance, width,
                                          height)  # fmt: skip
        return look_at(centre + distance * direction, centre)

    def _recentring(self, positions, centre, direction, distance, width, height) -> np.ndarray:
        """World shift (3,) of the target that centres the joints' mean picture box."""
        if self.projection.kind != "perspective":
            return np.zeros(3)
        poses = look_at(centre + distance * direction, centre)
        px = project(positions.reshape(len(positions), -1, 3), poses, self.projection, width,
                     height)  # fmt: skip
        box_centre = (np.nanmin(px, axis=1) + np.nanmax(px, axis=1)) / 2.0  # (F, 2)
        dx, dy = np.nanmean(box_centre, axis=0) - [width / 2.0, height / 2.0]
        metres_per_px = 2.0 * distance * np.tan(self.projection.yfov / 2.0) / height
        right, up = poses[:, :3, 0].mean(axis=0), poses[:, :3, 1].mean(axis=0)
        return metres_per_px * (dx * right - dy * up)

    def _fits(self) -> bool:
        return self.framing == "fit" and self.kind != "orbit"

    def _directions(self, positions: np.ndarray, fps: float) -> np.ndarray:
        """Unit vectors (F, 3) from the target to the camera."""
        F = positions.shape[0]
        azimuth = np.deg2rad(azimuth_of(self.viewpoint)) + heading_of(positions)
        if self.kind == "orbit":
            azimuth = azimuth + 2.0 * np.pi * np.arange(F) / (fps * self.orbit_period_s)
        azimuth = np.broadcast_to(azimuth, (F,))
        el = np.deg2rad(self.elevation_deg)
        return np.stack(
            [np.sin(azimuth) * np.cos(el), np.full(F, np.sin(el)), np.cos(azimuth) * np.cos(el)],
            axis=-1,
        )

    def _inside(self, positions, centre, direction, distance, width, height) -> bool:
        """Whether every joint projects inside the picture less the margins."""
        poses = look_at(centre + distance * direction, centre)
        lens = self.projection if self.projection.kind == "perspective" else replace(
            self.projection, ymag=1.0)  # fmt: skip
        pts = positions.reshape(len(positions), -1, 1, 3)
        pad = FIT_PAD_M * np.stack([poses[:, :3, 0], -poses[:, :3, 0], poses[:, :3, 1],
                                    -poses[:, :3, 1]], axis=1)  # fmt: skip
        pts = (pts + pad[:, None]).reshape(len(positions), -1, 3)
        px = project(pts, poses, lens, width, height)
        m = self.margin
        ok = np.isfinite(px).all(axis=-1)
        ok &= (px[..., 0] >= m * width) & (px[..., 0] <= (1 - m) * width)
        ok &= (px[..., 1] >= m * height) & (px[..., 1] <= (1 - m) * height)
        return bool(ok.all())

    def _fit_distance(self, positions, centre, direction, start, width, height) -> float:
        """Nearest distance (bisection, 1 % steps) at which :meth:`_inside` holds, on at
        most 120 frames spread over the clip; ``start`` (the sphere's) always fits."""
        if self.projection.kind == "orthographic":
            return start
        pick = np.unique(np.linspace(0, len(positions) - 1, min(120, len(positions))).astype(int))
        args = (positions[pick], centre[pick], direction[pick])
        lo, hi = 0.05 * start, start
        if not self._inside(*args, hi, width, height):
            return hi
        while hi - lo > 0.01 * hi:
            mid = 0.5 * (lo + hi)
            if self._inside(*args, mid, width, height):
                hi = mid
            else:
                lo = mid
        return hi

    def _target(self, positions: np.ndarray, fps: float) -> tuple[np.ndarray, float]:
        """Point looked at per frame (F, 3) and the radius (m) of a sphere around it
        that holds every joint of every frame."""
        F = positions.shape[0]
        flat = positions.reshape(F, -1, 3)
        if self.kind == "follow":
            centre = _low_pass(flat.mean(axis=1), fps, self.follow_smoothing_s)
            half = np.abs(flat - centre[:, None, :]).max(axis=(0, 1))
        else:
            lo, hi = flat.min(axis=(0, 1)), flat.max(axis=(0, 1))
            centre = np.broadcast_to((lo + hi) / 2.0, (F, 3))
            half = (hi - lo) / 2.0
        return centre, float(np.linalg.norm(half)) + 0.1

    def lens(self, positions: np.ndarray, fps: float, width: int, height: int) -> Projection:
        """The projection used for a clip: an orthographic ``ymag`` of None is fitted so
        that the sphere holding the figures fills the smaller image dimension."""
        p = self.projection
        if p.kind == "perspective" or p.ymag is not None:
            return p
        centre, radius = self._target(positions, fps)
        if not self._fits():
            return replace(p, ymag=radius / min(1.0, width / height))
        # orthographic fit: the half-height that holds every joint's camera-plane offset
        poses = look_at(centre + (radius + 2.0) * self._directions(positions, fps), centre)
        rel = positions.reshape(len(positions), -1, 3) - centre[:, None, :]
        x = np.einsum("fpc,fc->fp", rel, poses[:, :3, 0])
        y = np.einsum("fpc,fc->fp", rel, poses[:, :3, 1])
        half = max(np.abs(y).max(), np.abs(x).max() * height / width) / (1.0 - 2.0 * self.margin)
        return replace(p, ymag=float(half) + 1e-6)

    def _framing_distance(self, radius: float, width: int, height: int) -> float:
        """Distance at which a sphere of ``radius`` metres fits the smaller field of view."""
        if self.projection.kind == "orthographic":
            return radius + 2.0
        half_fov = self.projection.yfov / 2.0
        half_fov = min(half_fov, np.arctan(np.tan(half_fov) * width / height))
        return radius / np.sin(half_fov)

    def cameras(self, positions: np.ndarray, fps: float, width: int, height: int) -> list[Camera]:
        """One :class:`Camera` per frame (for projecting points in tests and analyses)."""
        lens = self.lens(positions, fps, width, height)
        return [
            Camera(lens, pose, width, height) for pose in self.poses(positions, fps, width, height)
        ]


def _low_pass(x: np.ndarray, fps: float, tau_s: float) -> np.ndarray:
    """Zero-phase first-order low-pass along axis 0 with time constant ``tau_s`` seconds.

    The straight line from the first to the last sample is taken out before filtering
    and put back after, so steady walking is followed exactly and only the sway and
    bounce about it are smoothed (no transients at the clip's ends).
    """
    if tau_s == 0 or x.shape[0] < 2:
        return x
    from scipy.signal import filtfilt

    s = np.linspace(0.0, 1.0, x.shape[0])[:, None]
    line = x[:1] + s * (x[-1:] - x[:1])
    alpha = 1.0 - np.exp(-1.0 / (fps * tau_s))
    b, a = [alpha], [1.0, alpha - 1.0]
    padlen = min(3 * max(len(a), len(b)), x.shape[0] - 1)
    return line + filtfilt(b, a, x - line, axis=0, padlen=padlen)
