"""Live synthesis for the frame loop: walkers and crowds advanced to content time k D.

DESIGN.md 7: with a measured refresh interval D the picture of refresh k shows the
walkers at synthesis time ``k D``. :class:`TimeLock` advances a synthesis in fixed
integration steps ``h = D / n`` (``n`` sub-steps per refresh, as many as the
primitives' step check asks for: ``h <= max_step_s``), so content time ``k D`` is
always a whole number ``k n`` of steps: a refresh that comes late (a dropped frame)
runs the missed steps and shows the content for its own time, never the next one
in line. Two refresh rates whose ``D / n`` agree run the very same steps.

Two kinds of synthesis are stepped:

* :class:`WalkerSynthesis`: N walkers of a learned SynergyModel
  (:class:`~synergy_core.synthesis.generator.OnlineGenerator`), with the live
  parameters a staircase can set per trial: the morph weight ``eta`` between the
  recorded gait cycle (``eta = 0``) and the synthesised one (``eta = 1``), the
  oscillator noise (4.8), and the inputs a participant can give: the one-shot
  trigger (4.3) and steering (turning morph, 5.12);
* :class:`CrowdSynthesis`: any crowd scenario (:mod:`synergy_core.crowd.scenario`),
  recorded-cycle bodies or online generators, with the coupling gain ``k`` set per
  trial and an interactive frequency perturbation of one avatar (thesis example 8).
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from synergy_core.errors import SynergyError
from synergy_core.synthesis.cycle_terms import gait_cycle_terms
from synergy_core.synthesis.generator import OnlineGenerator

#: Default largest integration step, seconds (2 sub-steps at 60 Hz, 1 at 120 Hz; the
#: shipped crowd scenarios step at 1/60 s).
MAX_STEP_S = 1.0 / 120.0
#: Relative slack on ``D / max_step`` before another sub-step is added, so that a
#: measured 16.67 ms interval still gives 2 steps of 1/120 s and not 3.
STEP_SLACK = 0.01


class LiveError(SynergyError, ValueError):
    """Impossible live-stimulus settings (names the parameter)."""


def substeps(interval_s: float, max_step_s: float = MAX_STEP_S) -> int:
    """Integration sub-steps per refresh: the smallest n with ``D / n <= max_step_s``.

    Parameters
    ----------
    interval_s : float
        Refresh interval D, seconds.
    max_step_s : float
        Largest step the primitives allow, seconds.
    """
    if not (interval_s > 0 and max_step_s > 0):
        raise LiveError(f"refresh interval and step must be positive: {interval_s}, {max_step_s}")
    return max(1, math.ceil(interval_s / max_step_s * (1.0 - STEP_SLACK)))


class TimeLock:
    """Advance a synthesis to content time ``k D`` in whole steps (DESIGN.md 7).

    Parameters
    ----------
    synthesis : WalkerSynthesis or CrowdSynthesis
        Has ``step() -> positions (N, J, 3)`` of step ``synthesis.step_s``.
    interval_s : float
        Refresh interval D, seconds; ``synthesis.step_s`` must be ``D / n``.

    Attributes
    ----------
    steps : int
        Integration steps taken since onset.
    positions : ndarray, shape (N, J, 3)
        World joint positions at the current content time, metres.
    """

    def __init__(self, synthesis, interval_s: float):
        self.synthesis = synthesis
        self.interval_s = float(interval_s)
        self.n_sub = round(self.interval_s / synthesis.step_s)
        if not math.isclose(self.n_sub * synthesis.step_s, self.interval_s, rel_tol=1e-9):
            raise LiveError(
                f"synthesis step {synthesis.step_s} s does not divide the refresh interval "
                f"{self.interval_s} s"
            )
        self.steps = 0
        self.positions = synthesis.positions

    def advance(self, content_time_s: float) -> np.ndarray:
        """Positions (N, J, 3) at ``content_time_s = k D``: runs the missing steps.

        Parameters
        ----------
        content_time_s : float
            Content time of the refresh, seconds since onset (``k D``; 0 shows the onset
            state). It is rounded to the step grid, on which ``k D`` lies.
        """
        target = int(round(content_time_s / self.synthesis.step_s))
        if target < self.steps:
            raise LiveError(
                f"content cannot go back in time ({content_time_s} s after {self.time_s} s)"
            )
        while self.steps < target:
            self.positions = self.synthesis.step()
            self.steps += 1
        return self.positions

    @property
    def time_s(self) -> float:
        """Content time of the current positions, seconds since onset."""
        return self.steps * self.synthesis.step_s


class MorphedGenerator(OnlineGenerator):
    """Online generator whose joint angles morph towards the recorded gait cycle.

    ``x = (1 - eta) x_rec(t) + eta x_syn`` where ``x_syn`` is the mixture (4.1) of
    the generator and ``x_rec(t)`` the recorded mean cycle of the avatar's style at
    the cycle time ``t`` of its first oscillator's phase (the angle-to-time map of
    :func:`~synergy_core.synthesis.generator.gait_cycle_terms`). Both share the
    oscillators and the foot-planted propagation, so only the joint-angle
    trajectories differ: ``eta = 0`` replays the recording, ``eta = 1`` is the
    online synthesis.

    Parameters
    ----------
    recorded : ndarray, shape (S, T, D), optional
        Recorded mean cycle of every model style, radians. Without it the generator
        is the plain online synthesis (how the core builds one to calibrate its
        heading correction).
    eta : float or ndarray, shape (N,)
        Morph weight of the synthesis, in [0, 1].
    *args, **kwargs
        As :class:`~synergy_core.synthesis.generator.OnlineGenerator`.
    """

    def __init__(self, *args, recorded: np.ndarray | None = None, eta=1.0, **kwargs):
        self._recorded = None
        super().__init__(*args, **kwargs)
        if recorded is None:
            return
        S, T, D = len(self.model.styles), self.model.T, len(self.model.dof_labels)
        recorded = np.asarray(recorded, float)
        if recorded.shape != (S, T, D):
            raise LiveError(f"recorded cycles have shape {recorded.shape}, expected {(S, T, D)}")
        eta = np.broadcast_to(np.asarray(eta, float), (self.n_avatars,)).copy()
        if np.any(eta < 0) or np.any(eta > 1):
            raise LiveError(f"morph weight eta must be in [0, 1], got {eta}")
        self.eta_recorded = eta
        self._recorded = np.concatenate([recorded, recorded[:, :1]], axis=1)  # cyclic
        self._angle_time = gait_cycle_terms(self.model, self.mapping)[1]

    def recorded_angles(self) -> np.ndarray:
        """Recorded cycle at each avatar's phase and style mix, radians, shape (N, D)."""
        z = self.mapping.scaled_state(self.osc[:, :1], self.omega0[:, None])[:, 0]
        theta = np.mod(np.arctan2(z[:, 1], z[:, 0]), 2 * np.pi)
        t = np.interp(theta, *self._angle_time)
        i = np.minimum(t.astype(np.intp), self.model.T - 1)
        f = (t - i)[:, None]
        R = self._recorded
        ra = R[self._style_a, i] + f * (R[self._style_a, i + 1] - R[self._style_a, i])
        rb = R[self._style_b, i] + f * (R[self._style_b, i + 1] - R[self._style_b, i])
        return ra + self._eta[:, None] * (rb - ra)

    def joint_angles(self) -> np.ndarray:
        synth = super().joint_angles()
        if self._recorded is None:  # during OnlineGenerator.__init__, or no recording
            return synth
        eta = self.eta_recorded[:, None]
        return eta * synth + (1.0 - eta) * self.recorded_angles()


def recorded_cycles(model) -> np.ndarray:
    """The recorded mean gait cycle of every style of ``model``, radians, (S, T, D).

    Recomputed from the model's provenance (dataset and clips, fetched and cached
    by :mod:`synergy_core.io.datasets`) with the same cycle detection as learning.
    """
    from synergy_core.body import gait
    from synergy_core.demixing.datamatrix import StyleMatrix
    from synergy_core.io.datasets import load_dataset

    prov = model.provenance or {}
    if "dataset" not in prov or "clips" not in prov:
        raise LiveError(
            "the model's provenance names no dataset and clips; the recorded cycles for "
            "morphing cannot be found (learn the model with `synergy learn`)"
        )
    clips = load_dataset(prov["dataset"], clips=list(prov["clips"]))
    matrix = StyleMatrix.from_cycle_set(gait.cycle_set(clips, T=model.T))
    if list(matrix.dof_labels) != list(model.dof_labels):
        raise LiveError("the recorded cycles' DOFs differ from the model's")
    missing = [s for s in model.styles if s not in matrix.styles]
    if missing:
        raise LiveError(f"no recorded cycles of the model's styles {missing}")
    return np.stack([matrix.trials[matrix.style_index(s)] for s in model.styles])


class WalkerSynthesis:
    """N live walkers of a learned model, stepped at ``step_s``.

    Parameters
    ----------
    model : SynergyModel
    step_s : float
        Integration step, seconds (``TimeLock`` needs ``D / n``).
    n_walkers : int
    style : str
        Gait style of every walker.
    eta : float or sequence of float
        Morph weight of the synthesis per walker (0: recorded cycle, 1: synthesised).
    recorded : ndarray, shape (S, T, D), optional
        Recorded cycles (:func:`recorded_cycles`); needed when any eta < 1.
    noise_sd : float
        Standard deviation of the dynamic noise on every oscillator's acceleration
        (4.8), rad/s^2 (white noise of that level at each step).
    noise_avatars : sequence of int, optional
        Walkers that get the noise (default all).
    phase : ndarray, shape (N,), optional
        Start phases, cycles.
    positions, headings : ndarray, optional
        Start floor positions (N, 2) in metres and headings (N,) in radians.
    seed : int
        Seed of the noise.
    one_shot_style : str, optional
        Style whose one-shot movement :meth:`trigger` starts.
    steer_styles : tuple of str
        Straight, left-turning and right-turning styles used by :meth:`steer`.
    """

    def __init__(
        self,
        model,
        step_s: float,
        n_walkers: int = 1,
        style: str = "straight",
        eta=1.0,
        recorded: np.ndarray | None = None,
        noise_sd: float = 0.0,
        noise_avatars=None,
        phase: np.ndarray | None = None,
        positions: np.ndarray | None = None,
        headings: np.ndarray | None = None,
        seed: int = 0,
        one_shot_style: str | None = None,
        steer_styles: tuple[str, str, str] = ("straight", "turn-left", "turn-right"),
    ):
        if not noise_sd >= 0:
            raise LiveError(f"noise_sd must be >= 0, got {noise_sd}")
        eta_arr = np.broadcast_to(np.asarray(eta, float), (int(n_walkers),))
        self.step_s = float(step_s)
        self.noise_sd = float(noise_sd)
        self.one_shot_style = one_shot_style
        self.steer_styles = steer_styles
        self.style = style
        self._rng = np.random.default_rng(seed)
        kwargs = dict(phase=phase, positions=positions, headings=headings)
        try:
            if np.all(eta_arr == 1.0):
                self.generator = OnlineGenerator(
                    model, int(n_walkers), style, self.step_s, **kwargs
                )
            else:
                if recorded is None:
                    recorded = recorded_cycles(model)
                self.generator = MorphedGenerator(
                    model, int(n_walkers), style, self.step_s,
                    recorded=recorded, eta=eta_arr, **kwargs,
                )  # fmt: skip
        except SynergyError as err:
            raise LiveError(f"live walker: {err}") from None
        g = self.generator
        self.positions = g.positions(g.joint_angles())
        self._noise_mask = np.zeros((g.n_avatars, 1))
        self._noise_mask[slice(None) if noise_avatars is None else list(noise_avatars)] = 1.0

    @property
    def skeleton(self):
        return self.generator.skeleton

    def step(self) -> np.ndarray:
        """One integration step; world joint positions (N, J, 3), metres."""
        noise = None
        if self.noise_sd > 0:
            shape = self.generator.osc.shape[:2]
            noise = self._rng.normal(0.0, self.noise_sd, shape) * self._noise_mask
        _, self.positions = self.generator.step(noise=noise)
        return self.positions

    def trigger(self, avatars=None) -> None:
        """Start the one-shot movement of ``one_shot_style`` now (4.3)."""
        if self.one_shot_style is None:
            raise LiveError("this walker has no one_shot_style to trigger")
        self.generator.trigger(self.one_shot_style, avatars)

    def steer(self, direction: str, avatars=None) -> None:
        """Walk straight, or turn fully left or right (turning morph, 5.12)."""
        straight, left, right = self.steer_styles
        target = {"straight": straight, "left": left, "right": right}.get(direction)
        if target is None:
            raise LiveError(f"steer direction must be straight, left or right, got {direction!r}")
        self.generator.set_morph(straight, target, 0.0 if target == straight else 1.0, avatars)


@lru_cache(maxsize=16)
def _built_crowd(scenario, step_s: float, k: float | None, seed: int | None):
    """The scenario (``fps = 1 / step_s``, gain ``k``, ``seed``) and its crowd at time 0.

    Cached per process: building a generator crowd fits the synergy mapping (seconds),
    too slow between two trials; each trial takes a copy.
    """
    from synergy_core import crowd as crowds

    sc = scenario if isinstance(scenario, crowds.Scenario) else crowds.load(scenario)
    if sc.body == "none":
        raise LiveError(f"{sc.source}: body = 'none' has no joints to show")
    changes = {"fps": 1.0 / step_s, "record_fps": 1.0 / step_s}
    if seed is not None:  # the random starting phases and jitter
        changes["seed"] = int(seed)
    if k is not None:
        c = sc.coupling
        if c is None:
            raise LiveError(f"{sc.source}: the scenario has no [coupling] whose k to set")
        from synergy_core.dynamics.coupling import CouplingGraph

        graph = CouplingGraph(c["topology"], k, alpha=c["alpha"], schedule=c["graph"].schedule)
        changes["coupling"] = {**c, "k": float(k), "graph": graph}
    sc = replace(sc, **changes)
    return sc, crowds.build(sc)


class CrowdSynthesis:
    """A live crowd scenario stepped at ``step_s``.

    Parameters
    ----------
    scenario : str or Path or Scenario
        A scenario file, a shipped scenario's name, or a loaded scenario; its body
        must give joint positions (a recorded-cycle library or a generator).
    step_s : float
        Integration step, seconds (replaces the scenario's ``fps``).
    k : float, optional
        Coupling gain between the avatars, 1/s (replaces the scenario's ``[coupling] k``).
    seed : int, optional
        Replaces the scenario's seed (random starting phases, jitter).
    """

    def __init__(self, scenario, step_s: float, k: float | None = None,
                 seed: int | None = None):  # fmt: skip
        self.step_s = float(step_s)
        if isinstance(scenario, str | Path):
            self.scenario, pristine = _built_crowd(str(scenario), self.step_s, k, seed)
        else:  # a loaded Scenario (not hashable): built for this trial only
            self.scenario, pristine = _built_crowd.__wrapped__(scenario, self.step_s, k, seed)
        self.crowd = copy.deepcopy(pristine)  # every trial starts from the same state
        self.positions = self._joints()

    def _joints(self) -> np.ndarray:
        joints = getattr(self.crowd, "joint_positions", None)
        return self.crowd.frame()["positions"] if joints is None else joints

    @property
    def skeleton(self):
        return self.crowd.skeleton

    def step(self) -> np.ndarray:
        """One integration step; world joint positions (N, J, 3), metres."""
        self.crowd.step()
        self.positions = self._joints()
        return self.positions

    def perturb(self, avatar: int, duration_s: float, frequency_scale: float) -> None:
        """Scale one avatar's gait frequency for ``duration_s`` from now (thesis example 8)."""
        from synergy_core.crowd import Perturbation

        if not 0 <= avatar < self.crowd.n:
            raise LiveError(f"perturbed avatar must be in 0..{self.crowd.n - 1}, got {avatar}")
        t = self.crowd.t
        self.crowd.perturbations.append(Perturbation(avatar, t, t + duration_s, frequency_scale))

    def contraction_bound(self) -> float:
        """Coupling gain k at which the contraction condition starts to hold, 1/s."""
        from synergy_core.dynamics.contraction import analyse_graph

        graph = self.crowd.coupling
        if graph is None:
            raise LiveError(f"{self.scenario.source}: no coupling, so no contraction bound")
        params = self.crowd.oscillator_params()
        return float(analyse_graph(graph, self.crowd.oscillator, params).bound)

    def dispersion(self) -> float:
        """Angular dispersion R of the coupled avatars' phases now (DESIGN.md 6)."""
        from synergy_core.dynamics.convergence import angular_dispersion

        return float(angular_dispersion(self.crowd.phases()[self.crowd.sync_set]))
