"""One session: the trial order, the stimulus of each trial, the answers, the files.

``Session`` is the central object of a session (its trial table): it checks everything
before the first trial (labels, output folder, stimulus files and checksums), then runs
the trials that are not yet in the trial file through a presenter and appends each
finished trial. Presenters: ``experiments.presentation.Display`` (PsychoPy window) and
``SyntheticPresenter`` (no window: ``synergy experiment simulate``, frames synthesised at
the nominal rate). Staircases are ``psychopy.data.StairHandler`` / ``QuestPlusHandler``;
on ``--resume`` they are replayed from the recorded answers (interleaved staircases:
``experiments.multistair``). A counterbalanced design (``experiments.counterbalance``)
runs with the participant's block order and key mapping: ``Session.design`` holds the
participant's keys.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace

import numpy as np

from experiments import catch as catch_trials
from experiments import counterbalance as cb
from experiments import responses
from experiments.bids import (
    COLUMNS,
    SessionPaths,
    SessionWriter,
    check_label,
    check_target,
)
from experiments.design import ExperimentDesign, Trial
from experiments.observer import Answer, SimulatedObserver
from experiments.presentation import TrialResult
from experiments.session_record import SessionRecord, software_versions
from experiments.sessionlock import FileLock
from experiments.stimset import StimulusSet, verify
from experiments.timing import stimulus_stats


@dataclass
class TrialPlan:
    """A trial with its stimulus file(s) chosen (rows of the manifest)."""

    trial: Trial
    condition: dict
    stimulus: dict
    target: dict | None = None
    target_side: str | None = None
    intensity: float | None = None
    foils: list = field(default_factory=list)
    stair: str | None = None

    @property
    def catch_key(self) -> str | None:
        """A catch trial's required answer (None on other trials)."""
        return self.trial.extras.get("catch_answer")

    def ordered(self, kind: str, n: int) -> list[dict]:
        """The choice's stimuli from the left: the target at its position, foils around."""
        names = responses.positions(kind, n)
        foils = iter(self.foils or [self.stimulus])
        return [self.target if p == self.target_side else next(foils) for p in names]


class Staircase:
    """A thin wrapper of PsychoPy's StairHandler / QuestPlusHandler over a factor's levels."""

    def __init__(self, design: ExperimentDesign, n_blocks: int = 1):
        from psychopy import data

        s = design.staircase
        self.levels = sorted(float(v) for v in design.factors[s["factor"]])
        n = s["n_trials"] * n_blocks  # n_trials per block, over the blocks it runs
        if s["method"] == "updown":
            self.handler = data.StairHandler(
                startVal=s["start"], stepSizes=s["steps"], nUp=s["n_up"], nDown=s["n_down"],
                nTrials=n, nReversals=0, stepType="lin",
                minVal=self.levels[0], maxVal=self.levels[-1],
            )  # fmt: skip
        else:
            c = SimulatedObserver.parameters(design)["choice"]
            self.handler = data.QuestPlusHandler(
                nTrials=n, intensityVals=self.levels,
                thresholdVals=np.linspace(self.levels[0], self.levels[-1], 21),
                slopeVals=[1.0, 2.0, 3.5, 5.0, 8.0], lowerAsymptoteVals=[c["guess"]],
                lapseRateVals=[c["lapse"]], responseVals=[1, 0], stimScale="linear",
                startIntensity=s["start"],
            )  # fmt: skip

    def next(self) -> float:
        """The level nearest to the staircase's next intensity."""
        x = float(next(self.handler))
        return min(self.levels, key=lambda v: abs(v - x))

    def add(self, correct: bool, level: float) -> None:
        self.handler.addResponse(int(correct), intensity=level)


class SyntheticPresenter:
    """Presents nothing: a virtual clock at the nominal refresh rate (simulations).

    The simulated observer's answer is taken directly; stimulus flips are synthesised at
    ``k D`` from the onset (no drops), other phases advance the clock only.
    """

    def __init__(self, design: ExperimentDesign, duration_s: float):
        self.design = design
        self.D = 1.0 / design.display["refresh_hz"]
        self.duration_s = duration_s
        self.t = 0.0

    def present(self, trial: int, plan: TrialPlan, answer: Answer) -> TrialResult:
        tl = self.design.timeline
        n = max(1, int(np.ceil(self.duration_s / self.D - 1e-9)))
        t0 = self.t + tl["fixation_s"]
        flips = t0 + np.arange(n) * self.D
        offset = t0 + n * self.D
        r_onset = t0 if tl["respond_during_stimulus"] else offset + tl["blank_s"]
        rt = r_onset + answer.rt_s - t0
        self.t = max(offset, r_onset + answer.rt_s) + tl["feedback_s"]
        ms = f"{self.D * 1e3:.6f}"
        frames = [f"{trial}\t{i}\t{f:.6f}\t{ms if i else 'n/a'}\t0\t{i * self.D:.6f}\tstimulus"
                  for i, f in enumerate(flips)]  # fmt: skip
        stats = stimulus_stats([None] + [self.D] * (n - 1), self.D)
        prompt_rt = None if tl["respond_during_stimulus"] else answer.rt_s
        if tl["rt_reference"] == "prompt":
            rt = prompt_rt
        return TrialResult(float(t0), float(offset), float(r_onset), answer.value, float(rt),
                           stats, frames, prompt_rt)  # fmt: skip


class Session(SessionRecord):
    """A participant's session of a design, resumable, with its BIDS files.

    Parameters
    ----------
    design : ExperimentDesign
    participant, session : str
        BIDS labels (letters and digits).
    out : path-like
        Root folder; files go to ``out/sub-P/ses-S/beh/``.
    stimset : StimulusSet or None
        None only for simulations without stimulus files.
    simulate : int, optional
        Seed of the simulated observer; None for a human.
    resume : bool
    durable : bool
        fsync each trial (off only for synthetic simulations).
    verify_files : bool
        Check every stimulus file against its SHA-256 (off only for simulations).
    """

    def __init__(self, design: ExperimentDesign, participant: str, session: str, out,
                 stimset: StimulusSet | None, simulate: int | None = None,
                 resume: bool = False, durable: bool = True,
                 verify_files: bool = True):  # fmt: skip
        self.participant = check_label("participant", participant)
        self.session = check_label("session", session)
        self.paths = SessionPaths.of(out, participant, session, design.name)
        self.stimset = stimset
        self.order = design.trials(participant, session)
        self.assignment = design.assignment(participant)
        if self.assignment is not None:  # the participant's key mapping
            design = replace(design, response_opts=design.response_opts
                             | {"keys": list(self.assignment.keys)})  # fmt: skip
        self.design = design
        self.plans = self._plans()
        self.verify_files = verify_files and stimset is not None
        if self.verify_files:
            verify(stimset, self._used_rows())
        self.observer = (
            None if simulate is None else SimulatedObserver(design, simulate, participant)
        )
        self.columns = self._columns()
        self.resume = resume
        self.durable = durable
        self.lock = FileLock(self.paths.lock, f"session sub-{self.participant} ses-"
                             f"{self.session} task-{design.name}")  # fmt: skip
        self.lock.check()  # refused now (before any window) when another process writes it
        check_target(self.paths, resume)
        self.writer: SessionWriter | None = None
        self.completed: list[dict] = []
        self.staircase = None
        self.participant_info: dict = {}
        #: add this participant to the dataset's participants.tsv when opening (a batch
        #: of simulations does it once for all, :func:`experiments.bids_dataset.register`)
        self.register_dataset = True
        self.wide = None
        self.clock_origin: float | None = None  # Unix time of the session clock's zero

    def open(self) -> None:
        """Open the trial files (new, or resumed at the next unanswered trial)."""
        self.acquire()
        if self.register_dataset:
            from experiments.bids_dataset import register

            try:
                register(self.paths.root, self.design, software_versions()["synergy-lab"],
                         {self.participant: self.participant_info})  # fmt: skip
            except BaseException:
                self.lock.release()
                raise
        self.writer = SessionWriter(self.paths, self.columns, resume=self.resume,
                                    durable=self.durable)  # fmt: skip
        self.completed = self.writer.completed
        self._check_resumed()
        previous = self._previous().get("Session", {})
        self.clock_origin = previous.get("clock_origin_unix")
        self.staircase, self._stair_block, self._n_stairs = None, None, 0
        if self.design.response == "staircase":
            self._stair_at(None)
            for row in self.completed:  # replay: the same answers give the same next level
                if row["trial_type"] == "main":
                    self._stair_at(row["block"]).next()
                    self.staircase.add(row["correct"] == "1", float(row["staircase_intensity"]))

    def _stair_at(self, block: str | None):
        """The staircase of a main trial of ``block`` (None: build the session's first).

        One staircase runs on over the blocks (``n_trials`` per block); with
        ``per_block = true`` each block starts a new one from the start level.
        """
        s = self.design.staircase
        per_block = bool(s.get("per_block"))
        if self.staircase is not None and (not per_block or self._stair_block in (None, block)):
            self._stair_block = block or self._stair_block
            return self.staircase
        if self.staircase is not None:
            self._stair_block, self._n_stairs = block, self._n_stairs + 1
        n_blocks = 1 if per_block else len(self.design.blocks)
        if s["stairs"]:
            from experiments.multistair import MultiStaircase

            levels = sorted(float(v) for v in self.design.factors[s["factor"]])
            seed = self.design.order_seed(self.participant, self.session) + self._n_stairs
            self.staircase = MultiStaircase(s, levels, seed, n_blocks)
        else:
            self.staircase = Staircase(self.design, n_blocks)
        return self.staircase

    # -- planning ----------------------------------------------------------------------

    def _columns(self) -> list[str]:
        cols = list(COLUMNS) + [f for f in self.design.factors if f not in COLUMNS]
        cols += ["trial_type", "response_onset_s", "answered_by"]
        if self.design.response in ("2afc", "nafc", "staircase"):
            cols += ["target_stimulus", "target_sha256", "target_side"]
        if self.design.response == "nafc":
            cols += ["stimuli_by_position"]
        if self.design.response == "staircase":
            cols += ["staircase_intensity"]
        if self.design.staircase.get("stairs"):
            cols += ["staircase_label"]
        cols += list(responses.COLUMNS)
        if self.design.catch:
            cols += list(catch_trials.COLUMNS)
        if self.design.counterbalance:
            cols += list(cb.COLUMNS)
        if "live" in self.design.stimuli:
            from experiments.live.design import columns as live_columns

            cols += [c for c in live_columns(self.design.stimuli["live"]) if c not in cols]
        from experiments.labhooks import columns as lab_columns

        cols += [c for c in lab_columns(self.design) if c not in cols]
        return cols

    def _rows_for(self, condition: dict) -> list[dict]:
        if self.stimset is None:
            name = "_".join(f"{k}-{v}" for k, v in condition.items())
            return [{"path": name, "sha256": None}]
        rows = self.stimset.matching(condition)
        if not rows:
            from experiments.stimset import StimulusError

            raise StimulusError(f"{self.stimset.manifest}: no stimulus for {condition}")
        return rows

    def _plans(self) -> list[TrialPlan]:
        seen: dict[str, int] = {}
        target = self.design.response_opts.get("target") or {}
        plans = []
        for trial in self.order:
            cond = dict(trial.condition)
            key = json.dumps(cond, sort_keys=True, default=str)
            occ = seen.get(key, 0)
            seen[key] = occ + 1
            plan = TrialPlan(trial, cond, {})
            if self.design.response == "staircase":
                plans.append(plan)  # its stimulus waits for the staircase's level
                continue
            rows = self._rows_for(cond)
            plan.stimulus = rows[occ % len(rows)]
            if self.design.response in ("2afc", "nafc"):
                trows = self._rows_for(cond | target)
                plan.target = trows[occ % len(trows)]
                plan.target_side = self._side(trial)
            if self.design.response == "nafc":  # n - 1 foils: the condition's rows in turn
                n = self.design.response_opts["alternatives"]
                plan.foils = [rows[(occ + j) % len(rows)] for j in range(n - 1)]
            plans.append(plan)
        return plans

    def _used_rows(self) -> list[dict]:
        """Manifest rows this session may show (a staircase: every level of its factor)."""
        rows = [p.stimulus for p in self.plans if p.stimulus]
        rows += [p.target for p in self.plans if p.target]
        rows += [f for p in self.plans for f in p.foils]
        if self.design.response == "staircase":
            factor = self.design.staircase["factor"]
            target = self.design.response_opts["target"]
            for cond in self.design.conditions():
                for level in self.design.factors[factor]:
                    c = cond | {factor: level}
                    rows += self._rows_for(c) + self._rows_for(c | target)
        return rows

    def _side(self, trial: Trial) -> str:
        seed = self.design.order_seed(self.participant, self.session) + trial.index
        names = responses.positions(self.design.response, self.design.response_opts["alternatives"])
        return names[int(np.random.default_rng(seed).integers(len(names)))]

    def _staircase_plan(self, plan: TrialPlan) -> None:
        main = plan.trial.trial_type == "main"
        level = self._stair_at(plan.trial.block).next() if main else max(self.staircase.levels)
        factor = self.design.staircase["factor"]
        plan.intensity = level
        if plan.trial.trial_type == "main":
            plan.stair = getattr(self.staircase, "label", None)
        plan.condition = plan.condition | {factor: level}
        target = self.design.response_opts["target"]
        plan.stimulus = self._rows_for(plan.condition)[0]
        plan.target = self._rows_for(plan.condition | target)[0]
        plan.target_side = self._side(plan.trial)
        if self.verify_files:
            verify(self.stimset, [plan.stimulus, plan.target])

    def _check_resumed(self) -> None:
        """Finished rows must be the start of this order (same design, seed, labels)."""
        for row, plan in zip(self.completed, self.plans, strict=False):
            if row["trial"] != str(plan.trial.index) or (
                self.design.response != "staircase" and row["stimulus"] != plan.stimulus["path"]
            ):
                from experiments.bids import SessionError

                raise SessionError(
                    f"{self.paths.trials}: trial {row['trial']} differs from this design's order "
                    "(another design version or seed?); it cannot be resumed"
                )

    @property
    def pending(self) -> list[TrialPlan]:
        return self.plans[len(self.completed):]

    # -- running -----------------------------------------------------------------------

    def answer(self, plan: TrialPlan) -> Answer | None:
        if self.observer is None:
            return None
        return self.observer.answer(plan.trial.index, plan.condition, plan.stimulus["path"],
                                    plan.target_side, plan.intensity, plan.catch_key)  # fmt: skip

    def row(self, plan: TrialPlan, result: TrialResult, answered_by: str) -> dict:
        """The trial TSV row of a finished trial."""
        correct = None
        if plan.catch_key is not None:
            correct = result.response == plan.catch_key
        elif self.design.response in ("2afc", "nafc", "staircase") and result.response is not None:
            correct = result.response == plan.target_side
        elif self.design.response == "yesno" and result.response is not None:
            (tf, tl), = self.design.response_opts["target"].items()
            correct = (result.response == "yes") == (str(plan.condition[tf]) == str(tl))
        row = {
            "participant": self.participant, "session": self.session,
            "block": plan.trial.block, "trial": plan.trial.index, "task": self.design.name,
            "stimulus": plan.stimulus["path"], "stimulus_sha256": plan.stimulus["sha256"],
            "onset_s": result.onset_s, "offset_s": result.offset_s,
            "response": result.response, "rt_s": result.rt_s, "correct": correct,
            **result.stats, **plan.condition,
            "trial_type": plan.trial.trial_type, "response_onset_s": result.response_onset_s,
            "answered_by": answered_by,
        }  # fmt: skip
        if plan.target is not None:
            row |= {"target_stimulus": plan.target["path"], "target_sha256": plan.target["sha256"],
                    "target_side": plan.target_side}  # fmt: skip
        if plan.intensity is not None:
            row["staircase_intensity"] = plan.intensity
        if plan.foils:
            n = self.design.response_opts["alternatives"]
            row["stimuli_by_position"] = ";".join(
                r["path"] for r in plan.ordered(self.design.response, n))
        row["staircase_label"] = plan.stair
        row["rt_prompt_s"] = result.rt_prompt_s
        return row | plan.trial.extras

    def finish_trial(self, plan: TrialPlan, result: TrialResult, answered_by: str,
                     extras: dict | None = None) -> dict:  # fmt: skip
        row = self.row(plan, result, answered_by) | (extras or {})
        self.writer.write_trial(row, result.frames)
        if self.wide is not None:  # the trial TSV is the record; the CSV follows it
            self._wide_row(row, save=self.durable)
        if self.staircase is not None and plan.trial.trial_type == "main":
            self.staircase.add(bool(row["correct"]), plan.intensity)
        return row

    def simulate(self) -> list[dict]:
        """Run the pending trials with the synthetic presenter (no window).

        The sidecar is written once, at the end (a simulation has nothing to lose).
        """
        self.open()
        try:
            rows = []
            duration = self.stimset.duration_s() if self.stimset else self.design.stimuli.get(
                "render", {}).get("duration_s", 2.0)  # fmt: skip
            if "live" in self.design.stimuli:
                duration = self.design.stimuli["live"]["duration_s"]
            presenter = SyntheticPresenter(self.design, duration)
            presenter.t = self._clock(time.time())
            self._open_wide(self.design.display["refresh_hz"])
            for plan in self.pending:
                if self.staircase is not None:
                    self._staircase_plan(plan)
                result = presenter.present(plan.trial.index, plan, self.answer(plan))
                rows.append(self.finish_trial(plan, result, "simulated"))
            self.writer.close()
            self.wide.save()
            self.sidecar({"refresh_hz_expected": self.design.display["refresh_hz"],
                          "refresh_hz_measured": None, "simulated": True, "window": None,
                          "xvfb": False}, completed=True)  # fmt: skip
        finally:
            self.close()
        return rows

    def run(self, display, xvfb: bool, answered_by: str = "human") -> list[dict]:
        """Run the pending trials in a PsychoPy ``Display``; instructions, breaks, the end.

        Raises
        ------
        experiments.presentation.SessionAborted
            On escape; every trial finished before it is in the files.
        """
        self.open()
        try:
            return self._run(display, xvfb, answered_by)
        finally:
            self.close()

    def _run(self, display, xvfb: bool, answered_by: str) -> list[dict]:
        # one clock: shift this run's zero so that its times continue the session's
        display.t_zero -= self._clock(time.time() - (display.core.getTime() - display.t_zero))
        self._open_wide(display.refresh.measured_hz)
        d = self.design
        info = {"refresh_hz_measured": display.refresh.measured_hz,
                "refresh_hz_expected": d.display["refresh_hz"], "vsync": display.refresh.vsync,
                "paced_to_nominal": not display.refresh.vsync, "refresh_interval_s": display.D,
                "window": list(display.win.size), "xvfb": xvfb, "simulated": False,
                "photodiode": d.display["photodiode"],
                "monitor": None if d.monitor is None else d.monitor.sidecar()}  # fmt: skip
        from experiments.labhooks import LabHooks

        lab = LabHooks(self, display)  # [triggers], [eyetracking]
        try:
            rows = self._trials(display, info | lab.sidecar(), answered_by, lab)
        finally:
            lab.close()
        self.writer.close()
        self.sidecar(info | lab.sidecar(), completed=True)
        display.screen(d.instructions["end_text"], None, None)
        return rows

    def _trials(self, display, info: dict, answered_by: str, lab) -> list[dict]:
        d = self.design
        self.sidecar(info, completed=False)
        auto = 0.05 if self.observer is not None else None
        if d.instructions["text"] and not self.completed:
            display.screen(d.instructions["text"], "space", auto)
        rows = []
        for plan in self.pending:
            if plan.trial.break_before:
                display.screen(d.instructions["break_text"], "space", auto)
            if self.staircase is not None:
                self._staircase_plan(plan)
            stim = self.make_stimulus(plan)
            lab.before_trial(plan)
            result = display.present(plan.trial.index, stim, self.answer(plan), plan.target_side,
                                     plan.catch_key)  # fmt: skip
            extras = stim.extra_columns() | lab.after_trial(plan)
            rows.append(self.finish_trial(plan, result, answered_by, extras))
        return rows

    def make_stimulus(self, plan: TrialPlan):
        """The TrialStimulus of a plan: one video, the forced-choice pair, or live walkers."""
        if "live" in self.design.stimuli:
            from experiments.live.design import live_stimulus

            seed = self.design.order_seed(self.participant, self.session) + plan.trial.index
            return live_stimulus(self.design.stimuli["live"], plan.condition, plan.intensity,
                                 plan.target_side, seed)
        from experiments.stimulus import PairStimulus, VideoStimulus

        h = self.design.display["stimulus_height_deg"]
        root = self.stimset.root
        if plan.target is None:
            return VideoStimulus(root / plan.stimulus["path"], h)
        opts = self.design.response_opts
        if self.design.response == "nafc" or opts["method"] == "mouse":
            from experiments.choice import row_stimulus

            n = opts["alternatives"]
            return row_stimulus(root, plan.ordered(self.design.response, n), h)
        sequential = opts["layout"] == "sequential"
        sides = {plan.target_side: plan.target,
                 "right" if plan.target_side == "left" else "left": plan.stimulus}  # fmt: skip
        x = 0.0 if sequential else h * 0.75
        return PairStimulus(VideoStimulus(root / sides["left"]["path"], h, -x),
                            VideoStimulus(root / sides["right"]["path"], h, x),
                            sequential, opts["isi_s"])  # fmt: skip

