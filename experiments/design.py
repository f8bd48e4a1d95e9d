"""Experiment designs: a TOML file validated on load, and the trial order it generates.

Psychopy-free, so ``synergy experiment check`` and ``synergy experiment simulate`` run
without a display. Every error names the file and the key (``[timeline.fixation_s]``).

A design (see ``experiments/naturalness-rating.toml``)::

    [experiment]   name (BIDS task label), seed,
                   response = rating | 2afc | nafc | yesno | staircase,
                   title, authors and dataset_name (BIDS dataset_description.json)
    [participant]  fields asked in the dialog, e.g. { age = "", handedness = ["right", "left"] }
    [display]      refresh_hz, width_cm, distance_cm, window, color, photodiode ...,
                   monitor (a calibrated monitor file, ``experiments.monitor``)
    [stimuli]      manifest = "stim/manifest.csv"   (a ``synergy stimuli batch`` output)
                   or batch = "naturalness" + render / factors overrides (generated on first use;
                   its models learned on dataset = a dataset name or a folder of one's own files)
    [factors]      design factor -> levels (manifest columns), crossed
    [conditions]   file = "conditions.csv" (or .xlsx): one condition per row, instead
                   of [factors] (``experiments.conditions``)
    [counterbalance] blocks, keys, between (``experiments.counterbalance``)
    [catch]        count or proportion, key, text (``experiments.catch``)
    [instructions] text, break_text, end_text
    [practice]     trials
    [[blocks]]     name, repeats, levels (the block's subset of factor levels)
    [order]        max_run_length, run_factor, break_every
    [timeline]     fixation_s, blank_s, response_window_s, respond_during_stimulus, feedback_s
    [response]     kind-specific: keys, method, labels, question, layout, target, isi_s,
                   alternatives (``experiments.responses``)
    [staircase]    factor, method (updown | questplus), start, steps, n_up, n_down, n_trials,
                   stairs (interleaved staircases), interleave
    [observer]     the simulated observer's parameters (``experiments.observer``)
    [triggers]     event markers: backend, codes, pulse_ms (``experiments.triggers``)
    [eyetracking]  ioHub eye tracker, fixation check (``experiments.eyetracking``)

Trial order (per participant and session): the conditions (factor levels crossed) are
repeated per block and shuffled with a seed derived from the design seed, the
participant and the session, under the run-length constraint; practice trials are drawn
from the same conditions first.
"""

from __future__ import annotations

import hashlib
import itertools
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from experiments import catch as catch_trials
from experiments import conditions as conditions_file
from experiments import counterbalance as cb
from experiments.eyetracking import KEYS as EYETRACKING_KEYS
from experiments.eyetracking import check_eyetracking
from experiments.ranges import check_display, check_fields, check_numbers
from experiments.ranges import check_keys as check_key_names
from experiments.triggers import KEYS as TRIGGER_KEYS
from experiments.triggers import check_triggers
from synergy_core import SynergyError


class DesignError(SynergyError, ValueError):
    """An experiment design is invalid; the message names the file and the key."""


RESPONSES = ("rating", "2afc", "nafc", "yesno", "staircase")
TABLES = {
    "experiment": {"name", "title", "seed", "response", "authors", "dataset_name"},
    "participant": {"fields"},
    "display": {"refresh_hz", "refresh_tolerance", "width_cm", "distance_cm", "window",
                "color", "photodiode", "photodiode_size_px", "stimulus_height_deg",
                "monitor", "dot_luminance_cd_m2"},
    "stimuli": {"manifest", "batch", "dataset", "render", "factors", "styles", "design",
                "live"},
    "factors": None,  # any manifest column
    "conditions": {"file"},
    "counterbalance": {"blocks", "keys", "between"},
    "catch": {"count", "proportion", "key", "text"},
    "instructions": {"text", "break_text", "end_text"},
    "practice": {"trials"},
    "blocks": {"name", "repeats", "levels"},
    "order": {"max_run_length", "run_factor", "break_every"},
    "timeline": {"fixation_s", "blank_s", "response_window_s", "respond_during_stimulus",
                 "feedback_s", "rt_reference"},
    "response": {"keys", "method", "labels", "question", "layout", "target", "isi_s",
                 "alternatives"},
    "staircase": {"factor", "method", "start", "steps", "n_up", "n_down", "n_trials",
                  "stairs", "interleave", "per_block"},
    "observer": {"rating", "choice", "yesno", "rt", "catch", "stimulus_seed"},
    "triggers": TRIGGER_KEYS,
    "eyetracking": EYETRACKING_KEYS,
}  # fmt: skip
DEFAULTS = {
    "display": {"refresh_hz": 60.0, "refresh_tolerance": 0.05, "width_cm": 53.0,
                "distance_cm": 60.0, "window": "1024x768", "color": [-1.0, -1.0, -1.0],
                "photodiode": False, "photodiode_size_px": 40, "stimulus_height_deg": 12.0,
                "monitor": ""},
    "timeline": {"fixation_s": 0.5, "blank_s": 0.2, "response_window_s": 5.0,
                 "respond_during_stimulus": False, "feedback_s": 0.0,
                 "rt_reference": "stimulus"},
    "instructions": {"text": "", "break_text": "Take a short break. Press space to go on.",
                     "end_text": "Thank you!"},
    "order": {"max_run_length": 0, "run_factor": "", "break_every": 0},
    "practice": {"trials": 0},
}  # fmt: skip
KEYS = {
    "rating": [str(i) for i in range(1, 8)],
    "2afc": ["left", "right"],
    "yesno": ["y", "n"],
    "staircase": ["left", "right"],
}
_LABEL = re.compile(r"[A-Za-z0-9]+")  # matched whole (fullmatch: no newline)


def fail(path: Path, key: str, problem: str):
    """Raise a :class:`DesignError` naming ``path`` and ``[key]``."""
    raise DesignError(f"{path}: [{key}] {problem}")


def _typed(path, key, value, kind, default=None):
    ok = isinstance(value, kind) and not (isinstance(value, bool) and kind is not bool)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value, ok = float(value), True
    if not ok:
        want = kind.__name__ if isinstance(kind, type) else "/".join(k.__name__ for k in kind)
        fail(path, key, f"must be {want}, got {value!r}")
    return value


def _merge(path: Path, raw: dict, table: str) -> dict:
    out = dict(DEFAULTS.get(table, {}))
    for key, value in raw.get(table, {}).items():
        if key in out:
            value = _typed(path, f"{table}.{key}", value, type(out[key]))
        out[key] = value
    return out


@dataclass(frozen=True)
class Trial:
    """One trial of a session's order.

    ``condition`` maps each design factor to its level; ``index`` is 1-based over the
    whole session (practice included); ``trial_type`` is ``practice`` or ``main``.
    """

    index: int
    block: str
    trial_type: str
    condition: dict
    break_before: bool = False
    extras: dict = field(default_factory=dict)


@dataclass(frozen=True)
class ExperimentDesign:
    """A validated experiment design (tables as dictionaries, defaults filled in)."""

    path: Path
    sha256: str
    name: str
    title: str
    seed: int
    response: str
    factors: dict
    participant_fields: dict
    display: dict
    stimuli: dict
    instructions: dict
    practice_trials: int
    blocks: list
    order: dict
    timeline: dict
    response_opts: dict
    staircase: dict
    observer: dict
    condition_rows: list | None = None
    counterbalance: dict = field(default_factory=dict)
    catch: dict = field(default_factory=dict)
    authors: tuple = ()  # BIDS dataset_description Authors
    dataset_name: str = ""  # BIDS dataset_description Name (default: the title)
    triggers: dict = field(default_factory=dict)  # [triggers] ({} when absent)
    eyetracking: dict = field(default_factory=dict)  # [eyetracking] ({} when absent)
    monitor: object = None  # experiments.monitor.MonitorSpec of [display] monitor, or None

    def conditions(self) -> list[dict]:
        """Every crossing of the factor levels, in the order of the file.

        With a conditions file, its rows. A staircase design's own factor is left out:
        the staircase sets it per trial.
        """
        skip = self.staircase.get("factor")
        if self.condition_rows is not None:
            out: list[dict] = []
            for row in self.condition_rows:
                cond = {k: v for k, v in row.items() if k != skip}
                if cond not in out or skip is None:
                    out.append(cond)
            return out
        names = [f for f in self.factors if f != skip]
        levels = [self.factors[f] for f in names]
        return [dict(zip(names, c, strict=True)) for c in itertools.product(*levels)]

    def assignment(self, participant: str) -> cb.Assignment | None:
        """The participant's counterbalancing cell (None without ``[counterbalance]``)."""
        return cb.assign(self.counterbalance, participant, self.blocks,
                         self.response_opts["keys"], self.factors)  # fmt: skip

    def block_conditions(self, block: dict, assignment: cb.Assignment | None) -> list[dict]:
        """The conditions of one block: its ``levels`` and the participant's group."""
        keep = dict(block.get("levels", {}))
        if assignment is not None and self.counterbalance.get("between"):
            keep[self.counterbalance["between"]] = [assignment.group]
        out = [c for c in self.conditions()
               if all(c.get(f, v[0]) in v for f, v in keep.items())]  # fmt: skip
        if not out:
            fail(self.path, "blocks", f"block {block['name']!r} has no condition left")
        return out

    def stair_trials(self) -> int:
        """Trials per block of a staircase design (all interleaved staircases together)."""
        stairs = self.staircase.get("stairs") or [self.staircase]
        return sum(s["n_trials"] for s in stairs)

    def order_seed(self, participant: str, session: str) -> int:
        """Seed of one participant's session order (same inputs -> same order)."""
        key = f"{self.seed}|{participant}|{session}".encode()
        return int.from_bytes(hashlib.sha256(key).digest()[:8], "little")

    def n_main_trials(self, participant: str = "1") -> int:
        """Main and catch trials of a participant's session (default: participant 1)."""
        return sum(t.trial_type != "practice" for t in self.trials(participant, "1"))

    def trials(self, participant: str, session: str) -> list[Trial]:
        """The session's full trial order: practice, then each block shuffled.

        Staircase designs list one trial per staircase step; the staircase chooses
        the level of its factor while the session runs (``condition`` holds the other
        factors' levels).
        """
        rng = np.random.default_rng(self.order_seed(participant, session))
        assignment = self.assignment(participant)
        blocks = {b["name"]: b for b in self.blocks}
        names = assignment.block_order if assignment else list(blocks)
        extras = assignment.columns() if assignment else {}
        first = self.block_conditions(blocks[names[0]], assignment)
        conds = first if assignment is not None else self.conditions()
        out: list[Trial] = []
        for _ in range(self.practice_trials):
            out.append(Trial(len(out) + 1, "practice", "practice",
                             conds[rng.integers(len(conds))], extras=extras))  # fmt: skip
        n_main = 0
        every = self.order["break_every"]
        for name in names:
            block = blocks[name]
            conds = self.block_conditions(block, assignment)
            if self.response == "staircase":
                items = [conds[i % len(conds)] for i in range(self.stair_trials())]
                items = [items[i] for i in rng.permutation(len(items))]
            else:
                items = self._constrained(rng, conds * block["repeats"])
            for cond, is_catch in catch_trials.insert(rng, self.catch, items, conds):
                brk = every > 0 and n_main > 0 and n_main % every == 0
                kind, more = ("catch", {"catch_answer": self.catch["key"]}) if is_catch else (
                    "main", {})  # fmt: skip
                out.append(Trial(len(out) + 1, name, kind, cond, brk, extras | more))
                n_main += 1
        return out

    def _constrained(self, rng: np.random.Generator, items: list[dict]) -> list[dict]:
        """Shuffle ``items`` so that no run of one level is longer than max_run_length."""
        limit = self.order["max_run_length"]
        factor = self.order["run_factor"]
        key = (lambda c: c[factor]) if factor else (lambda c: tuple(c.values()))
        if limit <= 0:
            return [items[i] for i in rng.permutation(len(items))]
        for _ in range(200):  # randomised greedy; restart on a dead end
            pool = list(rng.permutation(len(items)))
            seq: list[dict] = []
            while pool:
                run_key = key(seq[-1]) if seq else None
                run = 0
                for c in reversed(seq):
                    if key(c) != run_key:
                        break
                    run += 1
                allowed = [i for i in pool if not (run >= limit and key(items[i]) == run_key)]
                if not allowed:
                    break
                pick = allowed[0]
                pool.remove(pick)
                seq.append(items[pick])
            if not pool:
                return seq
        fail(self.path, "order.max_run_length", f"{limit} cannot be met with these blocks")

    def expected_duration_s(self, stimulus_s: float, rt_s: float = 1.0) -> float:
        """Expected session duration in seconds (breaks not counted).

        Per trial: fixation + stimulus + blank + ``rt_s`` (or, when responses come during
        the stimulus, nothing) + feedback.
        """
        t = self.timeline
        per = t["fixation_s"] + stimulus_s + t["blank_s"] + t["feedback_s"]
        per += 0.0 if t["respond_during_stimulus"] else rt_s
        return per * (self.practice_trials + self.n_main_trials())


def _factors(path: Path, raw: dict) -> dict:
    table = raw.get("factors")
    if not isinstance(table, dict) or not table:
        fail(path, "factors", "missing; it lists the levels of each design factor")
    out = {}
    for name, levels in table.items():
        if not isinstance(levels, list) or not levels:
            fail(path, f"factors.{name}", "a factor needs a non-empty list of levels")
        if len({str(v) for v in levels}) != len(levels):
            fail(path, f"factors.{name}", "levels must be distinct")
        for v in levels:
            if not isinstance(v, str | int | float) or isinstance(v, bool):
                fail(path, f"factors.{name}", f"level {v!r} must be a string or a number")
        out[name] = levels
    return out


def _blocks(path: Path, raw: dict, factors: dict) -> list[dict]:
    blocks = raw.get("blocks", [{"name": "main", "repeats": 1}])
    if not isinstance(blocks, list) or not blocks:
        fail(path, "blocks", "must be an array of tables [[blocks]] with name and repeats")
    out = []
    for i, b in enumerate(blocks):
        for key in b:
            if key not in TABLES["blocks"]:
                fail(path, f"blocks.{i}.{key}", "unknown key; keys are name, repeats, levels")
        name = _typed(path, f"blocks.{i}.name", b.get("name", f"block{i + 1}"), str)
        reps = _typed(path, f"blocks.{i}.repeats", b.get("repeats", 1), int)
        if not _LABEL.fullmatch(name) or name == "practice":
            fail(path, f"blocks.{i}.name", f"{name!r}: letters and digits, not 'practice'")
        if reps < 1:
            fail(path, f"blocks.{i}.repeats", "must be at least 1")
        entry = {"name": name, "repeats": reps}
        if "levels" in b:
            entry["levels"] = _block_levels(path, i, b["levels"], factors)
        out.append(entry)
    if len({b["name"] for b in out}) != len(out):
        fail(path, "blocks", "block names must be distinct")
    return out


def _block_levels(path: Path, i: int, levels, factors: dict) -> dict:
    """A block's ``levels = { factor = [levels] }``: the subset of conditions it shows."""
    if not isinstance(levels, dict) or not levels:
        fail(path, f"blocks.{i}.levels", "must be a table factor = [levels]")
    out = {}
    for f, want in levels.items():
        want = want if isinstance(want, list) else [want]
        if f not in factors:
            fail(path, f"blocks.{i}.levels.{f}", "is not a design factor")
        unknown = [v for v in want if v not in factors[f]]
        if unknown or not want:
            fail(path, f"blocks.{i}.levels.{f}", f"{unknown or want!r}: not levels of {f!r}")
        out[f] = want
    return out


def _response(path: Path, raw: dict, kind: str, factors: dict) -> dict:
    from experiments.responses import check_keys

    r = dict(raw.get("response", {}))
    keys = r.get("keys")
    if isinstance(keys, list) and all(isinstance(k, str) for k in keys):
        check_key_names(path, keys)  # named, distinct, not reserved by the session
    check_keys(path, r, kind)
    r["labels"] = r.get("labels", ["very unnatural", "very natural"])
    if not isinstance(r["labels"], list) or not all(isinstance(x, str) for x in r["labels"]):
        fail(path, "response.labels", "must be a list of texts (the slider's end labels)")
    r["question"] = _typed(path, "response.question", r.get("question", ""), str)
    r["layout"] = r.get("layout", "side-by-side")
    if r["layout"] not in ("side-by-side", "sequential"):
        fail(path, "response.layout", f"{r['layout']!r}: use side-by-side or sequential")
    r["isi_s"] = _typed(path, "response.isi_s", r.get("isi_s", 0.5), float)
    target = r.get("target", {})
    if kind in ("2afc", "nafc", "staircase", "yesno"):
        if not isinstance(target, dict) or len(target) != 1:
            fail(path, "response.target", 'needs one factor = level: { source = "original" }')
        (tf, tl), = target.items()
        if tf not in factors:
            fail(path, "response.target", f"factor {tf!r} is not in [factors]")
        if kind != "yesno" and tl in factors[tf]:
            fail(path, "response.target", f"the target level {tl!r} must not be a foil level")
    r["target"] = target
    return r


def _staircase(path: Path, raw: dict, kind: str, factors: dict) -> dict:
    s = dict(raw.get("staircase", {}))
    if kind != "staircase":
        if s:
            fail(path, "staircase", "only a design with response = 'staircase' has one")
        return {}
    factor = s.get("factor")
    if factor not in factors:
        fail(path, "staircase.factor", f"{factor!r} is not a design factor")
    levels = factors[factor]
    if not all(isinstance(v, int | float) for v in levels):
        fail(path, f"factors.{factor}", "the staircase factor needs numeric levels")
    if len(levels) < 2:
        fail(path, f"factors.{factor}", "the staircase factor needs at least 2 levels")
    s["method"] = s.get("method", "updown")
    if s["method"] not in ("updown", "questplus"):
        fail(path, "staircase.method", f"{s['method']!r}: use updown or questplus")
    s["start"] = _typed(path, "staircase.start", s.get("start", max(levels)), float)
    from experiments import multistair

    steps = s.get("steps", [abs(max(levels) - min(levels)) / 4.0])
    s["steps"] = multistair.check_steps(path, "staircase.steps", steps)
    if "start" in raw.get("staircase", {}):
        multistair.check_start(path, "staircase.start", s["start"], levels)
    multistair.check_factor_use(path, raw, factor)
    s["n_up"] = _typed(path, "staircase.n_up", s.get("n_up", 1), int)
    s["n_down"] = _typed(path, "staircase.n_down", s.get("n_down", 3), int)
    s["n_trials"] = _typed(path, "staircase.n_trials", s.get("n_trials", 30), int)
    if s["n_trials"] < 1:
        fail(path, "staircase.n_trials", "must be at least 1")
    s["per_block"] = _typed(path, "staircase.per_block", s.get("per_block", False), bool)
    multistair.check_stairs(path, s, levels)
    return s


def _lab(path: Path, raw: dict, display: dict) -> dict:
    """``[triggers]``, ``[eyetracking]`` and the ``[display] monitor`` file (relative to
    the design), checked by their modules (``experiments.triggers``, ``.eyetracking``,
    ``.monitor``)."""
    from experiments.monitor import MonitorError, load_monitor

    monitor = None
    if display["monitor"]:
        try:
            monitor = load_monitor(path.parent / display["monitor"])
        except MonitorError as err:
            fail(path, "display.monitor", str(err))
    lum = display.get("dot_luminance_cd_m2")
    if lum is not None:
        if monitor is None:
            fail(path, "display.dot_luminance_cd_m2", "needs [display] monitor (a calibrated "
                 "monitor file) to turn cd/m^2 into a colour")  # fmt: skip
        try:
            monitor.check_luminance(lum)
        except MonitorError as err:
            fail(path, "display.dot_luminance_cd_m2", str(err))
    eye = check_eyetracking(path, raw.get("eyetracking"))
    return {"triggers": check_triggers(path, raw.get("triggers")), "eyetracking": eye,
            "monitor": monitor}


def load(path: str | Path, overrides: dict | None = None) -> ExperimentDesign:
    """Read and validate an experiment design TOML.

    Parameters
    ----------
    path : path-like
    overrides : dict, optional
        Dotted key -> value, applied before validation (``--set observer.rt.mu=-0.5``).

    Raises
    ------
    DesignError
        Naming the file and the key.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
        raw = tomllib.loads(data.decode())
    except FileNotFoundError:
        raise DesignError(f"{path}: design file not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise DesignError(f"{path}: not valid TOML ({err})") from None
    for dotted, value in (overrides or {}).items():
        node = raw
        *parents, leaf = dotted.split(".")
        for p in parents:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                fail(path, dotted, "cannot be set: its parent is not a table")
        node[leaf] = value
    for table, keys in raw.items():
        if table not in TABLES:
            fail(path, table, f"unknown table; tables are {', '.join(TABLES)}")
        if keys is not None and not isinstance(keys, dict | list):
            fail(path, table, "must be a table")
        allowed = TABLES[table]
        if allowed is not None and isinstance(keys, dict):
            for key in keys:
                if key not in allowed:
                    known = ", ".join(sorted(allowed))
                    fail(path, f"{table}.{key}", f"unknown key; keys are {known}")
    check_numbers(path, raw)
    exp = raw.get("experiment", {})
    name = _typed(path, "experiment.name", exp.get("name", ""), str)
    if not _LABEL.fullmatch(name):
        fail(path, "experiment.name", f"{name!r}: the task label needs letters and digits only")
    seed = _typed(path, "experiment.seed", exp.get("seed", 0), int)
    kind = exp.get("response")
    if kind not in RESPONSES:
        fail(path, "experiment.response", f"{kind!r}: use one of {', '.join(RESPONSES)}")
    read = conditions_file.read(path, raw)
    factors = read[0] if read is not None else _factors(path, raw)
    fields = raw.get("participant", {}).get("fields", {})
    if not isinstance(fields, dict):
        fail(path, "participant.fields", "must be a table of field = default or [choices]")
    check_fields(path, fields)
    stim = dict(raw.get("stimuli", {}))
    sources = [k for k in ("manifest", "batch", "live") if k in stim]
    if len(sources) != 1:
        fail(path, "stimuli", "give exactly one of manifest (a file), batch (a stimulus "
             "design) or live (walkers synthesised during the trial)")
    if "live" in stim:
        from experiments.live.design import check as check_live

        stim["live"] = check_live(path, stim["live"], factors)
    for key in ("render", "factors", "styles", "design"):
        if not isinstance(stim.get(key, {}), dict):
            fail(path, f"stimuli.{key}", "must be a table")
    display = _merge(path, raw, "display")
    if display["refresh_hz"] <= 0:
        fail(path, "display.refresh_hz", "must be positive")
    check_display(path, display)
    timeline = _merge(path, raw, "timeline")
    for key, value in timeline.items():
        if key.endswith("_s") and value < 0:
            fail(path, f"timeline.{key}", "must not be negative")
    if timeline["response_window_s"] <= 0:
        fail(path, "timeline.response_window_s", "must be positive")
    if timeline["rt_reference"] not in ("stimulus", "prompt"):
        fail(path, "timeline.rt_reference", f"{timeline['rt_reference']!r}: use stimulus or prompt")
    if timeline["rt_reference"] == "prompt" and timeline["respond_during_stimulus"]:
        fail(path, "timeline.rt_reference", "no prompt is shown when responses come during "
             "the stimulus; use stimulus")  # fmt: skip
    order = _merge(path, raw, "order")
    if order["run_factor"] and order["run_factor"] not in factors:
        fail(path, "order.run_factor", f"{order['run_factor']!r} is not a design factor")
    practice = _merge(path, raw, "practice")["trials"]
    if practice < 0:
        fail(path, "practice.trials", "must not be negative")
    observer = raw.get("observer", {})
    blocks = _blocks(path, raw, factors)
    response_opts = _response(path, raw, kind, factors)
    authors = _typed(path, "experiment.authors", exp.get("authors", []), list)
    if not all(isinstance(a, str) and a.strip() for a in authors):
        fail(path, "experiment.authors", "must be a list of author names (strings)")
    design = ExperimentDesign(
        path=path, sha256=hashlib.sha256(data).hexdigest(), name=name,
        title=_typed(path, "experiment.title", exp.get("title", name), str), seed=seed,
        response=kind, factors=factors, participant_fields=fields, display=display,
        stimuli=stim, instructions=_merge(path, raw, "instructions"), practice_trials=practice,
        blocks=blocks, order=order, timeline=timeline, response_opts=response_opts,
        staircase=_staircase(path, raw, kind, factors), observer=observer,
        condition_rows=None if read is None else read[1],
        counterbalance=cb.check(path, raw, blocks, response_opts["keys"], factors),
        catch=catch_trials.check(path, raw, response_opts["keys"]),
        authors=tuple(authors),
        dataset_name=_typed(path, "experiment.dataset_name", exp.get("dataset_name", ""), str),
        **_lab(path, raw, display),
    )  # fmt: skip
    if design.catch and kind == "staircase":
        fail(path, "catch", "a staircase design has no catch trials (its trials are the "
             "staircase's steps)")  # fmt: skip
    from experiments.choice import check_fit

    check_fit(design)
    catch_trials.check_blocks(design)
    from experiments.observer import SimulatedObserver

    SimulatedObserver.validate(design)
    return design


def parse_overrides(items: list[str]) -> dict:
    """``KEY=VALUE`` strings (VALUE in TOML syntax, else a string) -> dotted dict."""
    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise DesignError(f"--set {item!r}: use KEY=VALUE, e.g. observer.rt.mu=-0.5")
        try:
            out[key] = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            out[key] = text
    return out
