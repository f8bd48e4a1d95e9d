"""``synergy experiment``: run, check and simulate experiment sessions.

- ``synergy experiment run DESIGN.toml --participant ID [--participant-info KEY=VALUE ...]
  [--session N] --out DIR [--simulate SEED] [--resume] [--window fullscreen|WxH]``
  (``--out`` is a BIDS dataset: docs/sessions.md)
- ``synergy experiment check DESIGN.toml``: validates everything a run needs (the design,
  its stimulus design, the trial order, every stimulus file: inside its set, checksum,
  decodes as listed), prints the number of trials and the expected duration; exit 2
  with one line on the first problem;
- ``synergy experiment simulate DESIGN.toml --out DIR --participants N [--sessions 1]
  [--seed S] [--set KEY=VALUE ...]``: the same session files, no window (CONTRACTS.md).

Nothing heavy is imported until a command runs (PsychoPy only for ``run``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from synergy_core.config import option

#: Seeds of simulated observers (a 32-bit unsigned integer).
SEED = option(0, 2**32 - 1, integer=True)


def _window(text: str) -> str:
    from experiments.ranges import window_problem

    problem = window_problem(text)
    if problem is None:
        return text
    raise argparse.ArgumentTypeError(f"--window {problem}")


def register(sub) -> None:
    """Add ``synergy experiment`` and its subcommands."""
    p = sub.add_parser("experiment", help="run, check and simulate experiment sessions")
    p.set_defaults(func=lambda args: p.print_help() or 0)
    s = p.add_subparsers(dest="experiment_command", metavar="SUBCOMMAND")

    r = s.add_parser("run", help="run a session in a PsychoPy window")
    r.add_argument("design", type=Path, help="experiment design TOML (experiments/*.toml)")
    r.add_argument("--participant", help="participant label (asked in a dialog when missing)")
    r.add_argument("--participant-info", action="append", default=[], metavar="KEY=VALUE",
                   help="a demographic for participants.tsv, e.g. age=31 (repeatable; "
                        "without --participant the dialog shows them)")
    r.add_argument("--session", default="1", help="session label (default 1)")
    r.add_argument("--out", type=Path, default=Path("data"), help="data root (default data/)")
    r.add_argument("--simulate", type=SEED, metavar="SEED", help="a simulated observer answers")
    r.add_argument("--simulate-input", choices=("direct", "xdotool"), default="direct",
                   help="simulated answers taken directly, or typed and clicked with xdotool")
    r.add_argument("--resume", action="store_true", help="continue an interrupted session")
    r.add_argument("--window", type=_window, help="fullscreen or WxH (default: the design's)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a design value, e.g. timeline.fixation_s=0.3")
    r.set_defaults(func=_run)

    from experiments.live.selftest import register as register_timing

    register_timing(s)

    c = s.add_parser("check", help="validate a design; trials, duration, missing stimuli")
    c.add_argument("design", type=Path)
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    c.set_defaults(func=_check)

    m = s.add_parser("simulate", help="simulated sessions without a window (same files)")
    m.add_argument("design", type=Path)
    m.add_argument("--out", type=Path, required=True)
    m.add_argument("--participants", type=option(1, 10000, integer=True), default=1)
    m.add_argument("--sessions", type=option(1, 100, integer=True), default=1)
    m.add_argument("--seed", type=SEED, default=0, help="simulation seed")
    m.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    m.set_defaults(func=_simulate)


def _load(args):
    from experiments.design import load, parse_overrides

    return load(args.design, parse_overrides(args.set))


def _check(args) -> int:
    from experiments.stimset import (
        check_conditions,
        check_factors,
        generated_folder,
        progress,
        resolve,
        verify,
    )

    design = _load(args)
    stimset = resolve(design, generate=False)
    check_factors(design, stimset)
    check_conditions(design, stimset)
    # an order constraint that cannot be met, in every counterbalancing cell
    first = design.assignment("1")
    for number in range(1, 1 + (first.n_cells if first is not None else 1)):
        design.trials(f"{number:02d}", "1")
    if stimset is not None:
        verify(stimset, stimset.rows)  # the first problem: one line, exit 2
    n = design.practice_trials + design.n_main_trials()
    print(f"{design.path}: valid ({design.response}, {len(design.conditions())} conditions)")
    print(f"trials: {n} ({design.practice_trials} practice + {design.n_main_trials()} main)")
    from experiments.labhooks import describe

    print("".join(f"{line}\n" for line in describe(design)), end="")
    if "live" in design.stimuli:
        duration = design.stimuli["live"]["duration_s"]
        print("stimuli: synthesised live during each trial")
    elif stimset is None:
        from experiments.stimset import batch_toml

        raw, _ = batch_toml(design)
        duration = float(raw.get("render", {}).get("duration_s", 4.0))
        folder = generated_folder(design)[0]
        state = progress(folder)
        if state is None:
            print(f"stimuli: not generated yet; the first run renders them into {folder}")
        else:
            print(f"stimuli: {state[0]} of {state[1]} files rendered (interrupted); the next "
                  f"run resumes the render in {folder}")  # fmt: skip
    else:
        duration = stimset.duration_s()
        print(f"stimuli: {len(stimset.rows)} files in {stimset.manifest}, each inside the "
              "set, with its checksum and decoding as listed")  # fmt: skip
    if design.response == "2afc" and design.response_opts["layout"] == "sequential":
        duration = 2 * duration + design.response_opts["isi_s"]
    minutes = design.expected_duration_s(duration) / 60.0
    print(f"expected duration: {minutes:.1f} min (1 s per answer assumed, breaks not counted)")
    return 0


def _simulate(args) -> int:
    import time

    from experiments.bids_dataset import register
    from experiments.session import Session, software_versions
    from experiments.stimset import resolve

    design = _load(args)
    stimset = resolve(design, generate=False)
    t0 = time.perf_counter()
    n = 0
    labels = [f"sim{p:03d}" for p in range(1, args.participants + 1)]
    version = software_versions()["synergy-lab"]
    register(args.out, design, version, {})  # a dataset that cannot take them: stop now
    for label in labels:
        for ses in range(1, args.sessions + 1):
            session = Session(design, label, str(ses), args.out, stimset,
                              simulate=args.seed, durable=False, verify_files=False)  # fmt: skip
            session.register_dataset = False  # once for all, below
            n += len(session.simulate())
    register(args.out, design, version, dict.fromkeys(labels, {}))
    dt = time.perf_counter() - t0
    print(f"{n} trials of {args.participants} simulated participants in {dt:.2f} s "
          f"-> {args.out}")  # fmt: skip
    return 0


def _ask_participant(design, given: dict) -> tuple[str, str, dict]:
    """The participant dialog: label, session and the design's demographic fields."""
    from psychopy import gui

    from experiments.bids import check_label
    from experiments.bids_dataset import check_info

    fields = {"participant": "", "session": "1"} | dict(design.participant_fields)
    for key, value in given.items():  # --participant-info fills the dialog in
        if isinstance(fields.get(key), list) and value in fields[key]:
            fields[key] = [value] + [c for c in fields[key] if c != value]
        else:
            fields[key] = value
    dlg = gui.DlgFromDict(fields, title=design.title, sortKeys=False)
    if not dlg.OK:
        from experiments.bids import SessionError

        raise SessionError("the participant dialog was cancelled; nothing was recorded")
    info = {k: v for k, v in fields.items() if k not in ("participant", "session")}
    info = check_info(info, dict(design.participant_fields), "participant dialog")
    label = check_label("participant", str(fields["participant"]).strip())
    return label, check_label("session", str(fields["session"]).strip()), info


def _run(args) -> int:
    from experiments.bids import check_label
    from experiments.bids_dataset import parse_info
    from experiments.presentation import Display, SessionAborted
    from experiments.session import Session
    from experiments.stimset import check_factors, resolve
    from experiments.xvfb import display_or_xvfb

    design = _load(args)
    if args.participant is not None:
        check_label("participant", args.participant)
    check_label("session", args.session)
    given = parse_info(args.participant_info, dict(design.participant_fields))
    stimset = resolve(design)
    check_factors(design, stimset)
    from experiments.labhooks import check_devices

    check_devices(design)  # eye tracker plugin, trigger port: before the window
    import os

    simulate = args.simulate

    def make_session(participant: str, label: str, info: dict) -> Session:
        s = Session(design, participant, label, args.out, stimset, simulate=simulate,
                    resume=args.resume)  # fmt: skip
        s.participant_info = info
        return s

    # everything is checked before the window opens (with --participant, before the display)
    session = None if args.participant is None else make_session(args.participant, args.session,
                                                                  given)  # fmt: skip
    xvfb = not os.environ.get("DISPLAY")
    with display_or_xvfb():
        if session is None:
            session = make_session(*_ask_participant(design, given))
        session.acquire()  # the only writer from here on (the log included)
        inject = simulate is not None and args.simulate_input == "xdotool"
        try:
            display = Display(session.design, args.window or design.display["window"],
                              session.paths.log, inject=inject)  # fmt: skip
        except BaseException:
            session.close()  # e.g. a refresh rate that does not match: the lock goes
            raise
        by = "human" if simulate is None else f"simulated-{args.simulate_input}"
        try:
            rows = session.run(display, xvfb, answered_by=by)
        except SessionAborted:
            print(f"stopped by escape; the finished trials are in {session.paths.trials}; "
                  "continue with --resume")  # fmt: skip
            return 1
        finally:
            display.close()
        dropped = sum(int(r["n_dropped"]) for r in rows)
        vsync = "" if display.refresh.vsync else " (no vsync: flips paced to the nominal rate)"
        print(f"{len(rows)} trials run ({len(session.completed)} were done before), {dropped} "
              f"dropped frames, refresh {display.refresh.measured_hz:.1f} Hz measured{vsync}")
        print(f"data: {session.paths.trials}", flush=True)
    return 0
