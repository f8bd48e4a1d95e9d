"""The design-key reference: every key of a design TOML, rendered to ``docs/design-keys.md``.

The keys a design may hold are the loader's own tables (``experiments.design.TABLES``),
their defaults ``experiments.design.DEFAULTS`` (and the observer's
``experiments.observer.TABLES``), their accepted ranges ``experiments.ranges.RANGES``;
this module adds what the code cannot say itself: each key's type and a one-line
description (:data:`DOC`). :func:`render` joins them into the reference; a test checks
that every key the loader accepts is described here and that the committed
``docs/design-keys.md`` is the rendered one. Regenerate it with
``python -m experiments.schema > docs/design-keys.md``.
"""

from __future__ import annotations

#: table -> key -> (type, default when not in the loader's DEFAULTS, description).
DOC: dict[str, dict[str, tuple[str, str, str]]] = {
    "experiment": {
        "name": ("string", "required", "Task label (BIDS task-<label>): letters and digits"),
        "title": ("string", "name", "Title shown in the participant dialog and the sidecar"),
        "seed": ("integer", "0", "Seed of the trial orders (with participant and session)"),
        "response": ("string", "required",
                     "rating | 2afc | nafc | yesno | staircase (docs/design-keys.md#responses)"),
        "authors": ("list of strings", "[]", "Authors (BIDS dataset_description.json Authors)"),
        "dataset_name": ("string", "title",
                         "Dataset name (BIDS dataset_description.json Name)"),
    },
    "participant": {
        "fields": ("table", "{}", "Dialog fields: name = default, or name = [choices]"),
    },
    "display": {
        "refresh_hz": ("number", "", "Expected refresh rate; a measured mismatch stops the run"),
        "refresh_tolerance": ("number", "", "Accepted refresh deviation, fraction of a frame"),
        "width_cm": ("number", "", "Screen width (PsychoPy Monitor)"),
        "distance_cm": ("number", "", "Viewing distance (PsychoPy Monitor)"),
        "window": ("string", "", "fullscreen or WIDTHxHEIGHT pixels"),
        "color": ("list of 3 numbers", "", "Background colour, PsychoPy rgb (-1..1)"),
        "photodiode": ("boolean", "", "A corner square, white on stimulus frames"),
        "photodiode_size_px": ("integer", "", "Side of the photodiode square"),
        "stimulus_height_deg": ("number", "", "Stimulus height, degrees of visual angle"),
        "monitor": ("string", "", "A calibrated monitor TOML in the design's folder: size, "
                    "distance, resolution, gamma or gamma table, luminance range (docs/lab.md)"),
        "dot_luminance_cd_m2": ("number", "", "Point-light dot luminance (needs [display] "
                                "monitor; converted through its gamma)"),
    },
    "stimuli": {
        "manifest": ("string", "", "A `synergy stimuli batch` manifest.csv (one source of three)"),
        "batch": ("string", "", "A stimulus batch design, rendered into the cache on first use"),
        "live": ("table", "", "Walkers synthesised during the trial (experiments/live/design.py)"),
        "dataset": ("string", "", "Dataset (or folder) the batch's models learn on"),
        "render": ("table", "", "Overrides of the batch's [render] table"),
        "factors": ("table", "", "Overrides of the batch's [factors] table"),
        "styles": ("table", "", "Overrides of the batch's [styles] table"),
        "design": ("table", "", "Overrides of the batch's [design] table"),
    },
    "factors": {
        "*": ("list", "required without [conditions]",
              "factor = [levels] (manifest columns), crossed into the conditions"),
    },
    "conditions": {
        "file": ("string", "required",
                 "CSV or XLSX in the design's folder, read with psychopy.data.importConditions: "
                 "one condition per row, one factor per column (instead of [factors])"),
    },
    "counterbalance": {
        "blocks": ("string", "none", "Block order: none | latin (Williams square when the "
                   "number of blocks is even, else cyclic) | williams | permutation"),
        "keys": ("string", "none", "Key mapping: none | reverse | latin | williams | "
                 "permutation of the response keys"),
        "between": ("string", "", "A design factor whose level is fixed per participant"),
    },
    "catch": {
        "count": ("integer", "", "Catch trials per main block (or proportion)"),
        "proportion": ("number", "", "Catch trials per block as a share of its trials"),
        "key": ("string", "space", "The required answer (not a response key)"),
        "text": ("string", "Attention check: press KEY", "The catch trial's prompt"),
    },
    "instructions": {
        "text": ("string", "", "Shown before the first trial (space goes on)"),
        "break_text": ("string", "", "Shown at each break"),
        "end_text": ("string", "", "Shown after the last trial"),
    },
    "practice": {"trials": ("integer", "", "Practice trials drawn from the conditions first")},
    "blocks": {
        "name": ("string", "blockN", "Block name: letters and digits, not 'practice'"),
        "repeats": ("integer", "1", "Repeats of each of the block's conditions"),
        "levels": ("table", "all", "factor = [levels]: the subset of conditions of this block"),
    },
    "order": {
        "max_run_length": ("integer", "", "Longest run of one level (0: no limit)"),
        "run_factor": ("string", "", "The factor of the run limit (empty: whole condition)"),
        "break_every": ("integer", "", "A break every N main trials (0: none)"),
    },
    "timeline": {
        "fixation_s": ("number", "", "Fixation cross before the stimulus"),
        "blank_s": ("number", "", "Blank after the stimulus"),
        "response_window_s": ("number", "", "Longest wait for an answer"),
        "respond_during_stimulus": ("boolean", "", "Answers accepted from the stimulus onset"),
        "feedback_s": ("number", "", "correct / wrong shown after forced choices (0: none)"),
        "rt_reference": ("string", "", "rt_s from the stimulus onset or from the prompt; "
                         "both are recorded (rt_s and rt_prompt_s)"),
    },
    "response": {
        "keys": ("list of strings", "by kind", "Response keys: rating 2..11 (1..7), 2afc and "
                 "staircase 2 (left, right), nafc one per alternative (1..n), yesno 2 (y, n)"),
        "method": ("string", "keys", "keys; rating: slider | vas (continuous); 2afc and "
                   "nafc: mouse (click on a stimulus)"),
        "labels": ("list of strings", "very unnatural, very natural", "Scale end labels"),
        "question": ("string", "", "Prompt of the response window"),
        "layout": ("string", "side-by-side", "2afc: side-by-side | sequential"),
        "target": ("table", "required for choices", "{ factor = level } of the target"),
        "isi_s": ("number", "0.5", "Blank between the two of a sequential 2afc"),
        "alternatives": ("integer", "2", "nafc: number of stimuli side by side (2..8)"),
    },
    "staircase": {
        "factor": ("string", "required", "The numeric factor the staircase sets"),
        "method": ("string", "updown", "updown (StairHandler) | questplus (QuestPlusHandler)"),
        "start": ("number", "largest level", "Start level"),
        "steps": ("list of numbers", "range / 4", "Step sizes"),
        "n_up": ("integer", "1", "Wrong answers before a step up"),
        "n_down": ("integer", "3", "Correct answers before a step down"),
        "n_trials": ("integer", "30", "Trials per block (of each interleaved staircase)"),
        "stairs": ("array of tables", "", "[[staircase.stairs]] label, start, steps, n_up, "
                   "n_down, n_trials: interleaved staircases (MultiStairHandler)"),
        "interleave": ("string", "random", "random | sequential | fullRandom"),
        "per_block": ("boolean", "false", "false: the staircase(s) run on across the blocks, "
                      "n_trials more per block; true: each block starts its own from start "
                      "(a threshold per block)"),
    },
    "observer": {
        "rating": ("table", "", "Simulated ratings: factor, means, sd_participant, "
                   "sd_stimulus, sd_noise, cutpoints (N - 1)"),
        "choice": ("table", "", "Simulated choices: factor, threshold, width, lapse, guess, "
                   "sigmoid, p_correct"),
        "yesno": ("table", "", "Simulated yes/no: factor, dprime, criterion"),
        "rt": ("table", "", "Simulated reaction times: shift_s, mu, sigma (log-normal)"),
        "catch": ("table", "", "Simulated catch answers: p_correct"),
        "stimulus_seed": ("integer", "experiment.seed", "Seed of the stimulus effects"),
    },
    "triggers": {
        "backend": ("string", "none", "lsl | parallel | serial | none (events file only)"),
        "address": ("string", "/dev/parport0", "parallel: device node or port address"),
        "port": ("string", "", "serial: the port, e.g. /dev/ttyUSB0 (required for serial)"),
        "baudrate": ("integer", "115200", "serial: baud rate"),
        "codes": ("table", "block 4, onset 1, offset 2, response 3",
                  "Marker code (1..255) per event: block, onset, offset, response"),
        "pulse_ms": ("number", "10", "parallel/serial: how long the code is held"),
        "stream_name": ("string", "synergy-markers", "lsl: the outlet's name (type Markers)"),
        "wait_for_consumer_s": ("number", "0", "lsl: wait this long for a recorder's inlet"),
    },
    "eyetracking": {
        "device": ("string", "required", "mousegaze (simulated, ioHub) | eyelink | tobii | "
                   "gazepoint"),
        "calibrate": ("string", "block", "block (before each block) | never"),
        "calibration": ("string", "THREE_POINTS", "THREE_POINTS | FIVE_POINTS | NINE_POINTS | "
                        "THIRTEEN_POINTS"),
        "sampling_rate": ("integer", "50", "Tracker sampling rate, Hz"),
        "fixation_radius_deg": ("number", "2.0", "Gaze within this radius of the cross ..."),
        "fixation_ms": ("number", "300", "... for this long starts the trial"),
        "fixation_timeout_s": ("number", "2.0", "Else the fixation is shown again after this"),
        "max_tries": ("integer", "3", "Fixation tries before the trial runs (fixation_ok 0)"),
        "settings": ("table", "{}", "More ioHub device settings (model_name, ...)"),
    },
}  # fmt: skip

RULES = """\
## Example

`experiments/naturalness-blocks.toml`: conditions from `naturalness-conditions.csv`, two
blocks (`levels`: avatars, point-light walkers) in Latin-square order, the keys of its
5-point scale reversed for every other pair of participants, one catch trial per block,
reaction times from the prompt.

## Counterbalancing rule

The participant number `p` is the integer formed by the digits of the participant label
(`01`, `sim001`, `P7` give 1, 1, 7; a counterbalanced design refuses a label without a
digit). With `B` block orders, `K` key mappings and `G` groups (levels of `between`),
the cell is `c = (p - 1) mod (B K G)`: block order `c mod B`, key mapping
`(c // B) mod K`, group `c // (B K)`. Any `B K G` consecutive participant numbers meet
every combination once; with `blocks = "latin"` over `B` participants each block is in
each position once. The sidecar's `Counterbalance` records the rule and the cell; the
trial columns `cb_cell`, `cb_block_order` and `cb_keys` repeat it per trial.

## Responses

| kind | answers (`response` column) | keys (default) | methods |
|---|---|---|---|
| rating | 1..N, N = number of keys (2..11); vas: 1..N continuous, 0.01 | 1..7 | keys, slider, vas |
| 2afc | left / right (first / second when sequential) | left, right | keys, mouse |
| nafc | position 1..n from the left (`alternatives` = n) | 1..n | keys, mouse |
| yesno | yes / no | y, n | keys |
| staircase | left / right; `staircase_label` names the interleaved stair | left, right | keys |

Catch trials (`trial_type = catch`) record the key pressed, the required answer in
`catch_answer` and `correct`; the analysis' catch rule uses them. `rt_s` is measured
from the stimulus onset (or the prompt, `rt_reference = "prompt"`); `rt_prompt_s` is
always the time from the prompt's first flip (`response_onset_s`).

## Staircases over blocks

A staircase design runs `n_trials` trials per block (of each interleaved stair). By
default one staircase (or set of interleaved stairs) runs on across the blocks: a block
is a rest, not a new measurement, so block 2 continues from block 1's last level and
the threshold uses every trial (two blocks of 30 are one staircase of 60). With
`per_block = true` each block starts a new staircase from `start`: one threshold per
block, e.g. blocks with different `levels` of the other factors. A resumed session
replays the recorded answers through the same staircase(s), so it continues at the
level an unbroken session would have shown.

## Checked before a session

Besides each key's type and range, `synergy experiment check` (and `run`) refuse: a
condition the session may show (a block's, a practice trial's, with each staircase
level and the choice target) that has no stimulus in the manifest, even when each level
is there; staircase `steps` that are not positive numbers, a `start` outside the
staircase factor's levels, a staircase factor with one level, or one fixed by
`counterbalance.between` or a block's `levels`; choices whose outer alternatives'
centres fall outside the window (`stimulus_height_deg` at `width_cm`, `distance_cm`);
`counterbalance.keys` with a slider, vas or mouse response; a response or catch key
that PsychoPy's keyboard never reports (key names are lower case: `space`, `return`,
`left`, `a`, `1`, `num_1`); a catch `proportion` that rounds to no catch trial in a
block.
"""


def _default(table: str, key: str, note: str) -> str:
    from experiments.design import DEFAULTS

    if key in DEFAULTS.get(table, {}):
        value = DEFAULTS[table][key]
        text = str(value).lower() if isinstance(value, bool) else repr(value)
        return f"`{text}`".replace("'", '"')
    return note


def _range(table: str, key: str) -> str:
    from experiments.ranges import RANGES

    spec = RANGES.get(f"{table}.{key}") or RANGES.get(f"{table}.{key}.*")
    if spec is None:
        return ""
    lo, hi, lo_open, integer = spec
    if lo is None:
        return "finite"
    lo_t, hi_t = (str(int(lo)), str(int(hi))) if integer else (f"{lo:g}", f"{hi:g}")
    return f"{'(' if lo_open else '['}{lo_t}, {hi_t}]" + (" whole" if integer else "")


def missing() -> list[str]:
    """Keys the loader accepts that :data:`DOC` does not describe, and the reverse."""
    from experiments.design import TABLES

    out = []
    for table, keys in TABLES.items():
        want = {"*"} if keys is None else set(keys)
        have = set(DOC.get(table, {}))
        out += [f"{table}.{k}: not described" for k in sorted(want - have)]
        out += [f"{table}.{k}: described, not accepted" for k in sorted(have - want)]
    return out


def render() -> str:
    """The design-key reference (Markdown), from the loader's tables and :data:`DOC`."""
    from experiments.observer import TABLES as OBSERVER

    lines = ["# Design keys", "",
             "Every key of an experiment design TOML (`experiments/*.toml`). Generated by",
             "`python -m experiments.schema > docs/design-keys.md` from the loader's tables",
             "(`experiments/design.py`, `experiments/ranges.py`, `experiments/schema.py`);",
             "do not edit by hand. Unknown tables and keys are refused with the file and the",
             "key; numbers outside their range are refused with the accepted range.", ""]
    for table, keys in DOC.items():
        head = f"[[{table}]]" if table == "blocks" else f"[{table}]"
        lines += [f"## `{head}`", "", "| key | type | default | range | description |",
                  "|---|---|---|---|---|"]  # fmt: skip
        for key, (kind, note, text) in keys.items():
            cells = [f"`{key}`", kind, _default(table, key, note), _range(table, key), text]
            lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
        if table == "observer":
            for name, defaults in OBSERVER.items():
                shown = ", ".join(f"{k} = {v!r}".replace("'", '"') for k, v in defaults.items())
                lines.append(f"| `{name}.*` defaults | | {shown} | | |")
        lines.append("")
    return "\n".join(lines) + "\n" + RULES


if __name__ == "__main__":
    print(render(), end="")
