"""Point-light dots one frame at a time, for live presentations.

:class:`FrameDots` gives, for the joint positions of one refresh and its content frame
index, the same dots as :func:`stimuli.render.point_light_dots` gives for that frame of
an offline clip: the markers of ``look.markers``
(:func:`synergy_core.body.markers.point_light_selection`, 13, Troje's 15 or a subset),
upright or inverted (``look.condition``, mirrored about each walker's mean height over
the preview, :func:`stimuli.pointlight.invert`), hidden where the walker's own body is
in front of them (``look.occlusion``, :func:`stimuli.occlusion.occluded`, NaN dots), or
the limited-lifetime dots of :class:`stimuli.lifetime.LimitedLifetime` (counter based,
so frame k is computed on its own), followed by the dots of a
:class:`stimuli.masks.Mask`. Everything that does not change during a trial (the
marker mapping, the lifetime object, the mask's dots over a preview of the trial, the
inversion's mean heights, the body's capsules) is built once; a frame costs one
gather, plus one hash of the dots for limited lifetime or one capsule test for
occlusion. The scrambled conditions (``spatial``, ``phase``) stay offline::

    dots = FrameDots(skeleton, Look(mode="pointlight", lifetime_frames=4, n_dots=8), seed)
    xyz = dots.positions(joints_k, k)          # (K, 3) world dots of content frame k
"""

from __future__ import annotations

import numpy as np

from stimuli.lifetime import LimitedLifetime
from stimuli.look import Look
from stimuli.masks import Mask
from stimuli.pointlight import PointLightError, invert_about

#: Point-light conditions shown live (the scrambled ones are drawn over the whole clip).
LIVE_CONDITIONS = ("upright", "inverted")


class FrameDots:
    """Per-frame point-light content of N walkers.

    Parameters
    ----------
    skeleton : synergy_core.body.skeleton.Skeleton
    look : Look
        ``markers``, ``condition`` (:data:`LIVE_CONDITIONS`), ``occlusion``,
        ``lifetime_frames``/``n_dots``, ``mask``/``mask_dots``/``mask_scale``.
    seed : int
        Seed of the lifetimes and the mask (as ``point_light_dots``' ``seed``).
    preview : ndarray, shape (F, N, J, 3), optional
        Joint positions of the whole presentation, frame by frame; needed by a mask
        (its region and its dots' trajectories come from them, as offline), by
        inversion (the mean heights) and by occlusion (the body's capsules, from its
        first frame's first walker).
    fps : float
        Frame rate of ``preview`` (a random mask's speed is per second).
    eye : ndarray, shape (3,), optional
        Camera position, metres, for occlusion (far along the view axis for an
        orthographic view).
    """

    def __init__(self, skeleton, look: Look, seed: int = 0, preview: np.ndarray | None = None,
                 fps: float = 60.0, eye: np.ndarray | None = None):  # fmt: skip
        from synergy_core.body.markers import point_light_selection

        if look.condition not in LIVE_CONDITIONS:
            raise PointLightError(f"live point lights are {' or '.join(LIVE_CONDITIONS)}; "
                                  f"{look.condition!r} scrambles over the whole clip "
                                  "(offline only)")  # fmt: skip
        needs = [what for what, on in (("a mask", look.mask is not None),
                                       ("inversion", look.condition == "inverted"),
                                       ("occlusion", look.occlusion)) if on]  # fmt: skip
        if needs and preview is None:
            raise PointLightError(f"{', '.join(needs)}: needs a preview of the "
                                  "presentation's positions")  # fmt: skip
        self.selection = point_light_selection(skeleton, look.markers)
        self.mid = None  # each walker's mean dot height over the preview, for inversion
        if look.condition == "inverted":
            self.mid = self.selection.positions(preview)[..., 1].mean(axis=(0, 2))
        self.body = None  # bones, radii and eye of occlusion (as offline: not with lifetime)
        if look.occlusion and look.lifetime_frames is None:
            if eye is None:
                raise PointLightError("occlusion needs the eye position")
            from stimuli.occlusion import capsules

            bones, radii = capsules(skeleton.parents, skeleton.names, preview[0, 0])
            self.body = (bones, radii, np.asarray(eye, float).reshape(1, 3))
        self.lifetime = None
        if look.lifetime_frames is not None:
            self.lifetime = LimitedLifetime(look.n_dots, look.lifetime_frames, seed)
            self.lifetime.segment_indices(self.selection.labels)  # the limbs' markers exist
        self.mask_dots = None
        if look.mask is not None:
            if preview is None:
                raise PointLightError("a mask needs a preview of the presentation's positions")
            mask = Mask(look.mask, look.mask_dots, seed, look.mask_scale)
            self.mask_dots = mask.positions(self.selection.positions(preview), fps)

    def n_dots(self, n_walkers: int) -> int:
        """Dots drawn per frame for ``n_walkers`` walkers (walkers' dots and the mask's)."""
        per = self.lifetime.n_dots if self.lifetime else len(self.selection.labels)
        return n_walkers * per + (0 if self.mask_dots is None else self.mask_dots.shape[1])

    def positions(self, joints: np.ndarray, frame: int) -> np.ndarray:
        """World dots (K, 3) of content frame ``frame`` from joint positions (N, J, 3).

        Walker dots first (walker by walker), then the mask's dots of that frame (the
        last preview frame after the preview's end). Dots the body hides are NaN.
        """
        markers = self.selection.positions(joints)
        if self.mid is not None:
            markers = invert_about(markers, self.mid)
        if self.lifetime is not None:
            markers = self.lifetime.positions(markers[None], self.selection.labels,
                                              np.array([frame]))[0]  # fmt: skip
        elif self.body is not None:
            from stimuli.occlusion import occluded

            bones, radii, eye = self.body
            if self.mid is not None:  # the body stands on its head with its dots
                joints = invert_about(joints, self.mid)
            hide = occluded(markers[None], joints[None], self.selection.joints, bones, radii,
                            eye)[0]  # fmt: skip
            markers = np.where(hide[..., None], np.nan, markers)
        dots = markers.reshape(-1, 3)
        if self.mask_dots is None:
            return dots
        return np.concatenate([dots, self.mask_dots[min(frame, len(self.mask_dots) - 1)]])
