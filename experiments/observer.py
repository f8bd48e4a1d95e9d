"""The simulated observer of DESIGN.md 7: answers from a known model, for tests and power.

Parameters come from the design's ``[observer]`` tables (CONTRACTS.md):

- ``[observer.rating]`` ``factor``, ``means`` (level -> latent mean), ``sd_participant``,
  ``sd_stimulus``, ``sd_noise``, ``cutpoints`` (6 increasing thresholds). The latent
  rating ``r* = mu_condition + u_participant + v_stimulus + e`` (u, v, e normal) is cut
  into 1..7: the rating is 1 + the number of cutpoints below r*.
- ``[observer.choice]`` forced choice: ``P(correct | x) = g + (1 - g - l) F((x - a) / b)``
  with ``threshold`` a, ``width`` b, ``lapse`` l, ``guess`` g (0.5) and ``sigmoid``
  F = logistic | normal, where x is the staircase factor's level; without an intensity,
  ``p_correct`` (a number, or a table level -> probability keyed on ``factor``).
- ``[observer.yesno]`` ``dprime`` (number or table keyed on ``factor``), ``criterion`` c:
  ``P(yes) = Phi(+d/2 - c)`` for a signal (the target level), ``Phi(-d/2 - c)`` otherwise.
- ``[observer.rt]`` shifted log-normal: ``rt = shift_s + exp(mu + sigma z)`` seconds.

Stimulus effects v are drawn once per stimulus from ``stimulus_seed`` (default: the
design seed), so all participants share them (crossed design); the participant offset u
from the simulation seed and the participant id. Every draw is written to the sidecar.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np

from experiments.design import ExperimentDesign, fail

RATING = {"factor": "", "means": {}, "sd_participant": 0.5, "sd_stimulus": 0.3,
          "sd_noise": 1.0, "cutpoints": [1.5, 2.5, 3.5, 4.5, 5.5, 6.5]}  # fmt: skip
CHOICE = {"factor": "", "threshold": 0.5, "width": 0.1, "lapse": 0.02, "guess": 0.5,
          "sigmoid": "logistic", "p_correct": 0.75}  # fmt: skip
YESNO = {"factor": "", "dprime": 1.0, "criterion": 0.0}
RT = {"shift_s": 0.25, "mu": -0.7, "sigma": 0.35}
TABLES = {"rating": RATING, "choice": CHOICE, "yesno": YESNO, "rt": RT}


def _hash_seed(*parts) -> int:
    key = "|".join(str(p) for p in parts).encode()
    return int.from_bytes(hashlib.sha256(key).digest()[:8], "little")


def _phi(z: float) -> float:
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))


@dataclass(frozen=True)
class Answer:
    """What the observer answers: ``value`` (rating 1..7, 'left'/'right', 'yes'/'no')."""

    value: object
    rt_s: float


class SimulatedObserver:
    """An observer that answers a design's trials from the model of DESIGN.md 7.

    Parameters
    ----------
    design : ExperimentDesign
    seed : int
        Simulation seed (``--simulate SEED``); with the participant id it seeds the
        participant offset and the per-trial noise.
    participant : str
    """

    def __init__(self, design: ExperimentDesign, seed: int, participant: str):
        self.design = design
        self.seed = seed
        self.params = self.parameters(design)
        self.participant = participant
        rng = np.random.default_rng(_hash_seed("observer", seed, participant))
        self.participant_offset = float(rng.normal(0.0, self.params["rating"]["sd_participant"]))
        self.stimulus_effects: dict[str, float] = {}

    @staticmethod
    def parameters(design: ExperimentDesign) -> dict:
        """The observer tables with defaults filled in."""
        raw = design.observer
        out = {}
        for name, defaults in TABLES.items():
            table = dict(defaults)
            table.update(raw.get(name, {}))
            out[name] = table
        out["stimulus_seed"] = raw.get("stimulus_seed", design.seed)
        return out

    @classmethod
    def validate(cls, design: ExperimentDesign) -> None:
        """Check the ``[observer]`` tables; raise DesignError naming the key."""
        path = design.path
        for name, table in design.observer.items():
            if name == "stimulus_seed":
                if not isinstance(table, int):
                    fail(path, "observer.stimulus_seed", "must be an integer")
                continue
            for key in table:
                if key not in TABLES[name]:
                    fail(path, f"observer.{name}.{key}",
                         f"unknown key; keys are {', '.join(TABLES[name])}")  # fmt: skip
        p = cls.parameters(design)
        cuts = p["rating"]["cutpoints"]
        if len(cuts) != 6 or list(cuts) != sorted(cuts):
            fail(path, "observer.rating.cutpoints", "needs 6 increasing thresholds")
        for name in ("rating", "choice", "yesno"):
            factor = p[name]["factor"]
            if factor and factor not in design.factors:
                fail(path, f"observer.{name}.factor", f"{factor!r} is not a design factor")
        r = p["rating"]
        if design.response == "rating" and r["factor"]:
            missing = [str(v) for v in design.factors[r["factor"]] if str(v) not in r["means"]]
            if missing:
                fail(path, "observer.rating.means", f"no mean for {', '.join(missing)}")
        for key in ("sd_participant", "sd_stimulus", "sd_noise"):
            if r[key] < 0:
                fail(path, f"observer.rating.{key}", "must not be negative")
        c = p["choice"]
        if c["sigmoid"] not in ("logistic", "normal"):
            fail(path, "observer.choice.sigmoid", "use logistic or normal")
        if c["width"] <= 0 or not 0 <= c["lapse"] < 1 - c["guess"]:
            fail(path, "observer.choice", "needs width > 0 and 0 <= lapse < 1 - guess")
        if p["rt"]["sigma"] < 0:
            fail(path, "observer.rt.sigma", "must not be negative")

    # -- the model ---------------------------------------------------------------------

    def stimulus_effect(self, stimulus: str) -> float:
        """v_stimulus, drawn once per stimulus from the design's stimulus seed."""
        if stimulus not in self.stimulus_effects:
            rng = np.random.default_rng(_hash_seed(self.params["stimulus_seed"], stimulus))
            self.stimulus_effects[stimulus] = float(
                rng.normal(0.0, self.params["rating"]["sd_stimulus"])
            )
        return self.stimulus_effects[stimulus]

    def _level_value(self, table: dict, name: str, condition: dict, value_key: str) -> float:
        value = table[value_key]
        if isinstance(value, dict):
            return float(value[str(condition[table["factor"]])])
        return float(value)

    def p_correct(self, condition: dict, intensity: float | None) -> float:
        """Probability of a correct forced choice (DESIGN.md 7)."""
        c = self.params["choice"]
        if intensity is None:
            return self._level_value(c, "choice", condition, "p_correct")
        z = (intensity - c["threshold"]) / c["width"]
        f = 1.0 / (1.0 + math.exp(-z)) if c["sigmoid"] == "logistic" else _phi(z)
        return c["guess"] + (1.0 - c["guess"] - c["lapse"]) * f

    def answer(self, trial: int, condition: dict, stimulus: str, target_side: str | None = None,
               intensity: float | None = None) -> Answer:  # fmt: skip
        """Answer one trial (the same trial of the same participant always alike).

        Parameters
        ----------
        trial : int
            The trial's index in the session; with the seed and the participant it
            seeds this trial's noise, so a resumed session answers as an unbroken one.
        condition : dict
            Factor -> level of the trial.
        stimulus : str
            Stimulus name (for the stimulus effect of ratings).
        target_side : str, optional
            'left' or 'right' (first or second) for forced choice.
        intensity : float, optional
            The staircase factor's level.
        """
        rng = np.random.default_rng(_hash_seed("trial", self.seed, self.participant, trial))
        kind = self.design.response
        if kind == "rating":
            r = self.params["rating"]
            mu = float(r["means"].get(str(condition[r["factor"]]), 4.0)) if r["factor"] else 4.0
            latent = mu + self.participant_offset + self.stimulus_effect(stimulus)
            latent += float(rng.normal(0.0, r["sd_noise"]))
            value: object = 1 + int(np.searchsorted(r["cutpoints"], latent))
        elif kind == "yesno":
            y = self.params["yesno"]
            d = self._level_value(y, "yesno", condition, "dprime")
            (tf, tl), = self.design.response_opts["target"].items()
            signal = str(condition[tf]) == str(tl)
            p_yes = _phi((d / 2.0 if signal else -d / 2.0) - y["criterion"])
            value = "yes" if rng.random() < p_yes else "no"
        else:
            correct = rng.random() < self.p_correct(condition, intensity)
            other = {"left": "right", "right": "left"}[target_side]
            value = target_side if correct else other
        r = self.params["rt"]
        rt = r["shift_s"] + math.exp(r["mu"] + r["sigma"] * rng.standard_normal())
        return Answer(value, float(rt))

    def sidecar(self) -> dict:
        """The true parameters and this participant's draws, for the sidecar."""
        return {
            "model": "DESIGN.md 7",
            "seed": self.seed,
            **self.params,
            "participant_offset": self.participant_offset,
            "stimulus_effects": dict(sorted(self.stimulus_effects.items())),
        }
