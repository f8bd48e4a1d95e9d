"""The simulated observer of DESIGN.md 7: answers from a known model, for tests and power.

Parameters come from the design's ``[observer]`` tables (CONTRACTS.md):

- ``[observer.rating]`` ``factor``, ``means`` (level -> latent mean), ``sd_participant``,
  ``sd_stimulus``, ``sd_noise``, ``cutpoints`` (N - 1 increasing thresholds for an
  N-point scale; default 1.5, 2.5, ..., N - 0.5). The latent rating
  ``r* = mu_condition + u_participant + v_stimulus + e`` (u, v, e normal) is cut into
  1..N: the rating is 1 + the number of cutpoints below r*. A visual-analogue slider
  (``method = "vas"``) answers r* itself, clipped to 1..N and rounded to 0.01.
- ``[observer.choice]`` forced choice: ``P(correct | x) = g + (1 - g - l) F((x - a) / b)``
  with ``threshold`` a, ``width`` b, ``lapse`` l, ``guess`` g (0.5) and ``sigmoid``
  F = logistic | normal, where x is the staircase factor's level; without an intensity,
  ``p_correct`` (a number, or a table level -> probability keyed on ``factor``). An
  n-alternative choice (nafc) answers the target's position with ``p_correct``, else
  one of the other positions at random.
- ``[observer.yesno]`` ``dprime`` (number or table keyed on ``factor``), ``criterion`` c:
  ``P(yes) = Phi(+d/2 - c)`` for a signal (the target level), ``Phi(-d/2 - c)`` otherwise.
- ``[observer.rt]`` shifted log-normal: ``rt = shift_s + exp(mu + sigma z)`` seconds.
- ``[observer.catch]`` ``p_correct``: a catch trial is answered with its required key
  with this probability, else with one of the response keys at random.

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
CATCH = {"p_correct": 0.97}
TABLES = {"rating": RATING, "choice": CHOICE, "yesno": YESNO, "rt": RT, "catch": CATCH}


def _hash_seed(*parts) -> int:
    key = "|".join(str(p) for p in parts).encode()
    return int.from_bytes(hashlib.sha256(key).digest()[:8], "little")


def _phi(z: float) -> float:
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))


@dataclass(frozen=True)
class Answer:
    """What the observer answers: ``value`` (rating 1..N, 'left'/'right', a position
    '1'..'n', 'yes'/'no', or a catch trial's key name)."""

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
        n = len(design.response_opts["keys"]) if design.response == "rating" else 7
        if "cutpoints" not in raw.get("rating", {}):
            out["rating"]["cutpoints"] = [i + 0.5 for i in range(1, n)]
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
        n = len(design.response_opts["keys"]) if design.response == "rating" else 7
        if len(cuts) != n - 1 or list(cuts) != sorted(cuts):
            fail(path, "observer.rating.cutpoints", f"needs {n - 1} increasing thresholds "
                 f"(one between each two of the {n} points)")  # fmt: skip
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
        if not 0 <= p["catch"]["p_correct"] <= 1:
            fail(path, "observer.catch.p_correct", "must be a probability (0 to 1)")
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
               intensity: float | None = None, catch_key: str | None = None) -> Answer:  # fmt: skip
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
        catch_key : str, optional
            A catch trial's required answer.
        """
        rng = np.random.default_rng(_hash_seed("trial", self.seed, self.participant, trial))
        kind = self.design.response
        opts = self.design.response_opts
        if catch_key is not None:
            keys = list(opts["keys"])
            ok = rng.random() < self.params["catch"]["p_correct"]
            value: object = catch_key if ok else keys[int(rng.integers(len(keys)))]
        elif kind == "rating":
            r = self.params["rating"]
            mid = (len(opts["keys"]) + 1) / 2.0
            mu = float(r["means"].get(str(condition[r["factor"]]), mid)) if r["factor"] else mid
            latent = mu + self.participant_offset + self.stimulus_effect(stimulus)
            latent += float(rng.normal(0.0, r["sd_noise"]))
            if opts["method"] == "vas":
                value = round(min(max(latent, 1.0), float(len(opts["keys"]))), 2)
            else:
                value = 1 + int(np.searchsorted(r["cutpoints"], latent))
        elif kind == "yesno":
            y = self.params["yesno"]
            d = self._level_value(y, "yesno", condition, "dprime")
            (tf, tl), = self.design.response_opts["target"].items()
            signal = str(condition[tf]) == str(tl)
            p_yes = _phi((d / 2.0 if signal else -d / 2.0) - y["criterion"])
            value = "yes" if rng.random() < p_yes else "no"
        else:
            from experiments.responses import positions

            correct = rng.random() < self.p_correct(condition, intensity)
            others = [p for p in positions(kind, opts["alternatives"]) if p != target_side]
            pick = 0 if len(others) == 1 else int(rng.integers(len(others)))
            value = target_side if correct else others[pick]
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
