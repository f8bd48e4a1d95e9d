"""The fuzz batch of ``tests/test_fuzz_readers.py``, run in a child process of its own.

Run as ``python tests/fuzz_readers_child.py OUT_DIR``: under the memory limit its parent
set, every case (a real file of the cached datasets, mutated by hypothesis: bytes
flipped, lines cut or repeated, numbers replaced by 1e308, nan, -0, huge ints,
underscores, nesting, huge declared sizes) is read with a time limit. A case passes when
the reader refuses it with one line (a :class:`SynergyError` naming the file) or reads
it and the result passes the plausibility rules. Failures are collected, not raised, so
that the batch reports all of them (``OUT_DIR/report.json``); ``OUT_DIR/current.txt``
names the case being read, so that a crash of the process names its case.
"""

from __future__ import annotations

import io
import json
import re
import shutil
import signal
import sys
import tempfile
import traceback
import warnings
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from synergy_core.body.markers import Markers
from synergy_core.errors import SynergyError
from synergy_core.io.asfamc import read_asf_amc
from synergy_core.io.bodies_npz import read_body_npz
from synergy_core.io.bvh import read_bvh
from synergy_core.io.c3d import read_c3d
from synergy_core.io.datasets import fetch
from synergy_core.io.deepmimic import read_deepmimic

#: Cases per format (300 in all) and the time limit of one case, seconds.
CASES = {"bvh": 70, "asf/amc": 70, "deepmimic": 70, "body-npz": 70, "c3d": 20}
CASE_SECONDS = 30.0

HOSTILE = ["1e308", "-1e308", "1e309", "nan", "NaN", "inf", "-inf", "-0", "0", "1_0",
           "9" * 400, "9" * 5000, "True", "true", '"1"', "[1]", "1e-320", "-5", "0x1F",
           "", "\u0661", "1,5", "+", "."]  # fmt: skip
_NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


class CaseTimeout(Exception):
    """A case ran past :data:`CASE_SECONDS` (a hang)."""


def _alarm(signum, frame):
    raise CaseTimeout


# -- mutations of a file's bytes -------------------------------------------------------

_byte_ops = st.one_of(
    st.tuples(st.just("flip"), st.integers(0, 1 << 30), st.integers(0, 255)),
    st.tuples(st.just("cut"), st.integers(0, 1 << 30), st.just(0)),
    st.tuples(st.just("drop-line"), st.integers(0, 1 << 30), st.just(0)),
    st.tuples(st.just("repeat-line"), st.integers(0, 1 << 30), st.integers(1, 50)),
    st.tuples(st.just("number"), st.integers(0, 1 << 30), st.integers(0, len(HOSTILE) - 1)),
    st.tuples(st.just("nest"), st.integers(0, 1 << 30), st.sampled_from([3, 300, 100_000])),
)
mutations = st.lists(_byte_ops, min_size=1, max_size=4)


def mutate(data: bytes, ops) -> bytes:
    """``data`` with the mutations ``ops`` applied in turn."""
    for op, where, arg in ops:
        if not data:
            break
        if op == "flip":
            k = where % len(data)
            data = data[:k] + bytes([arg]) + data[k + 1 :]
        elif op == "cut":
            data = data[: where % len(data)]
        elif op in ("drop-line", "repeat-line"):
            lines = data.split(b"\n")
            k = where % len(lines)
            lines[k : k + 1] = [] if op == "drop-line" else [lines[k]] * (arg + 1)
            data = b"\n".join(lines)
        elif op == "number":
            found = list(_NUMBER.finditer(data))
            if found:
                m = found[where % len(found)]
                data = data[: m.start()] + HOSTILE[arg].encode() + data[m.end() :]
        elif op == "nest":
            k = where % len(data)
            data = data[:k] + b"[" * arg + data[k:k + 1] + b"]" * arg + data[k + 1 :]
    return data


# -- what a successful read must satisfy ------------------------------------------------


def implausible(result) -> list[str]:
    """What is impossible in a read result (empty when it passes the rules)."""
    problems = []

    def check(ok: bool, what: str) -> None:
        if not ok:
            problems.append(what)

    check(np.isfinite(result.fps) and 0.1 <= result.fps <= 1e5, f"fps {result.fps}")
    if isinstance(result, Markers):
        xyz = result.positions
        check(not np.isinf(xyz).any(), "infinite marker")
        check(not (np.abs(np.nan_to_num(xyz)) > 1e4).any(), "marker beyond 10 km")
        return problems
    skel = result.skeleton
    check(skel.parents[0] == -1 and all(0 <= p < j for j, p in enumerate(skel.parents) if j),
          "joints not a tree with parents first")  # fmt: skip
    check(np.isfinite(skel.offsets).all() and np.abs(skel.offsets).max() <= 1e4, "offset")
    root = result.root_positions
    check(np.isfinite(root).all() and np.abs(root).max() <= 1e4, "root beyond 10 km")
    rot = result.rotations
    check(np.isfinite(rot).all(), "non-finite rotation")
    if np.isfinite(rot).all():
        eye = np.einsum("...ji,...jk->...ik", rot, rot)
        check(np.abs(eye - np.eye(3)).max() < 1e-5, "rotation not orthonormal")
    local = result.local_translations
    check(local is None or (np.isfinite(local).all() and np.abs(local).max() <= 1e4),
          "joint translation")  # fmt: skip
    return problems


# -- the batch ----------------------------------------------------------------------------


class Batch:
    """Runs cases, counts them by format and outcome, and collects the failures."""

    def __init__(self, out: Path):
        self.out = out
        self.work = Path(tempfile.mkdtemp(prefix="fuzz-"))
        self.counts: dict[str, dict[str, int]] = {}
        self.failures: list[str] = []

    def run(self, fmt: str, what: str, read, path: Path, names: tuple[str, ...] = ()) -> None:
        """Read ``path`` with ``read``; an error must name it (or one of ``names``)."""
        names = names or (path.name,)
        (self.out / "current.txt").write_text(f"{fmt}: {what}\n")
        outcome = "read"
        signal.setitimer(signal.ITIMER_REAL, CASE_SECONDS)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                result = read(path)
        except SynergyError as err:
            outcome = "refused"
            message = str(err)
            if "\n" in message or not any(name in message for name in names):
                self.failures.append(f"{fmt} {what}: message not one line naming the file: "
                                     f"{message[:300]!r}")  # fmt: skip
        except CaseTimeout:
            outcome = "hang"
            self.failures.append(f"{fmt} {what}: no answer within {CASE_SECONDS} s")
        except BaseException as err:  # noqa: BLE001 - a traceback is what is counted
            if isinstance(err, KeyboardInterrupt):
                raise
            outcome = "traceback"
            tail = traceback.format_exc().strip().splitlines()[-3:]
            self.failures.append(f"{fmt} {what}: {type(err).__name__}: {' | '.join(tail)}")
        else:
            problems = implausible(result)
            if problems:
                outcome = "impossible"
                self.failures.append(f"{fmt} {what}: accepted {', '.join(problems)}")
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        by = self.counts.setdefault(fmt, {})
        by[outcome] = by.get(outcome, 0) + 1

    def report(self) -> None:
        total = sum(sum(c.values()) for c in self.counts.values())
        (self.out / "report.json").write_text(json.dumps(
            {"cases": total, "counts": self.counts, "failures": self.failures}, indent=1))


def _settings(fmt: str):
    return settings(max_examples=CASES[fmt], derandomize=True, database=None, deadline=None,
                    phases=[Phase.explicit, Phase.generate],
                    suppress_health_check=list(HealthCheck))  # fmt: skip


def _short_text(path: Path, frame_lines: int, marker: bytes) -> bytes:
    """A real text file cut to its header and first ``frame_lines`` lines after ``marker``."""
    raw = path.read_bytes()
    at = raw.index(marker)
    lines = raw[at:].split(b"\n")
    return raw[:at] + b"\n".join(lines[:frame_lines]) + b"\n"


def fuzz_text(batch: Batch, fmt: str, data: bytes, name: str, read) -> None:
    @_settings(fmt)
    @given(ops=mutations)
    def case(ops):
        path = batch.work / name
        path.write_bytes(mutate(data, ops))
        batch.run(fmt, repr(ops)[:200], read, path)

    case()


def fuzz_asfamc(batch: Batch) -> None:
    files = fetch("asf-amc")
    asf = files["test.asf"].read_bytes()
    amc = files["test.amc"].read_bytes()
    amc = amc[: re.search(rb"(?m)^21\r?$", amc).start()]  # 20 frames

    @_settings("asf/amc")
    @given(target=st.sampled_from(["asf", "amc"]), ops=mutations)
    def case(target, ops):
        (batch.work / "t.asf").write_bytes(mutate(asf, ops) if target == "asf" else asf)
        (batch.work / "t.amc").write_bytes(mutate(amc, ops) if target == "amc" else amc)
        batch.run("asf/amc", f"{target} {ops!r}"[:200], lambda p: read_asf_amc(
            batch.work / "t.asf", p), batch.work / "t.amc", ("t.asf", "t.amc"))  # fmt: skip

    case()


def _npy(array: np.ndarray, shape=None) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    raw = buf.getvalue()
    if shape is not None:  # a header that lies about the shape (same length)
        n = int.from_bytes(raw[8:10], "little")
        header = raw[10 : 10 + n].replace(repr(array.shape).encode(), repr(shape).encode())
        header = header.rstrip(b" \n")
        header += b" " * (n - len(header) - 1) + b"\n"
        raw = raw[:10] + header + raw[10 + n :]
    return raw


def fuzz_npz(batch: Batch) -> None:
    import zipfile

    path = fetch("amp-humanoid")["humanoid_run.npz"]
    with np.load(path) as doc:
        arrays = {k: doc[k] for k in ("fps", "body_names", "body_positions", "body_rotations")}
    raw = path.read_bytes()
    values = st.sampled_from([1e308, -1e308, np.nan, np.inf, -0.0, 0.0, 1e9, 1e-320])
    array_ops = st.one_of(
        st.tuples(st.just("value"), st.sampled_from(sorted(arrays)), st.integers(0, 1 << 30),
                  values),
        st.tuples(st.just("dtype"), st.sampled_from(sorted(arrays)),
                  st.sampled_from(["complex128", "bool", "U8", "int8", "float16"]), st.just(0)),
        st.tuples(st.just("shape"), st.sampled_from(sorted(arrays)),
                  st.sampled_from([(10**9, 10**6, 3), (0,), (2**62,), (3, 0, 4)]), st.just(0)),
        st.tuples(st.just("fps"), st.just("fps"),
                  st.sampled_from([True, "60", [60, 30], 0, -60, 1e308, np.nan, 60j]),
                  st.just(0)),
    )  # fmt: skip

    @_settings("body-npz")
    @given(kind=st.sampled_from(["bytes", "arrays"]), ops=mutations,
           edits=st.lists(array_ops, min_size=1, max_size=3))  # fmt: skip
    def case(kind, ops, edits):
        target = batch.work / "m.npz"
        if kind == "bytes":
            target.write_bytes(mutate(raw, ops))
            what = repr(ops)
        else:
            members = {k: _npy(v) for k, v in arrays.items()}
            for op, key, arg, value in edits:
                a = np.array(arrays[key])
                if op == "value" and a.size and a.dtype.kind == "f":
                    a = a.copy()
                    with np.errstate(over="ignore"):  # 1e308 in float32 is inf: meant
                        a.flat[arg % a.size] = value
                    members[key] = _npy(a)
                elif op == "dtype":
                    try:
                        members[key] = _npy(a.astype(arg))
                    except (ValueError, TypeError):
                        pass
                elif op == "shape":
                    members[key] = _npy(a, shape=arg)
                elif op == "fps":
                    members[key] = _npy(np.array(arg))
            with zipfile.ZipFile(target, "w") as z:
                for k, v in members.items():
                    z.writestr(k + ".npy", v)
            what = repr(edits)
        batch.run("body-npz", f"{kind} {what}"[:200], read_body_npz, target)

    case()


def fuzz_c3d(batch: Batch) -> None:
    raw = fetch("plug-in-gait")["dynamic.c3d"].read_bytes()
    params = (raw[0] - 1) * 512, (raw[0] - 1 + raw[(raw[0] - 1) * 512 + 2]) * 512
    c3d_ops = st.lists(st.tuples(st.sampled_from(["header", "parameters", "data"]),
                                 st.integers(0, 1 << 30), st.integers(0, 255)),
                       min_size=1, max_size=8)  # fmt: skip

    @_settings("c3d")
    @given(ops=c3d_ops)
    def case(ops):
        data = bytearray(raw)
        for region, where, value in ops:
            lo, hi = {"header": (0, 512), "parameters": params,
                      "data": (params[1], len(raw))}[region]  # fmt: skip
            data[lo + where % (hi - lo)] = value
        path = batch.work / "m.c3d"
        path.write_bytes(bytes(data))
        batch.run("c3d", repr(ops)[:200], read_c3d, path)

    case()


def main(out: Path) -> int:
    signal.signal(signal.SIGALRM, _alarm)
    batch = Batch(out)
    walk = fetch("deepmimic")["humanoid3d_walk.txt"].read_bytes()
    fuzz_text(batch, "deepmimic", walk, "clip.txt", read_deepmimic)
    bvh = _short_text(fetch("bvh-rigs")["test_mocapbank.bvh"], 40, b"Frame Time")
    bvh = re.sub(rb"Frames:\s*\d+", b"Frames: 39", bvh)
    fuzz_text(batch, "bvh", bvh, "take.bvh", read_bvh)
    fuzz_asfamc(batch)
    fuzz_npz(batch)
    fuzz_c3d(batch)
    batch.report()
    shutil.rmtree(batch.work)
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
