"""The child process in which :func:`synergy_core.io.c3d.read_c3d` lets ezc3d parse a file.

ezc3d 1.7.2 is native code: a corrupt parameter section can crash it (SIGSEGV: 3 of 40
random mutants of a real file in the issue 22 audit) or make it allocate without end, and
a crash in the process that reads would end every command reading a folder. So the
file is parsed here, in a process of its own (``python .../c3d_child.py PATH LIMIT``,
run as a script so that it imports only numpy and ezc3d) under a memory limit; the
reader turns a crash, a timeout or an error into one line naming the file.

Output on stdout: one line of JSON (the ``POINT`` parameters the reader uses), then the
points (4, M, F) as ``.npy`` bytes. An error exits with status 2 and its message as the
last line on stderr.
"""

from __future__ import annotations

import json
import resource
import sys

import numpy as np

#: The ``POINT`` parameters passed back to the reader.
PARAMETERS = ("LABELS", "LABELS2", "LABELS3", "LABELS4", "UNITS", "RATE", "Y_SCREEN")


def _plain(value) -> list:
    """A parameter's value as a JSON list (of str or float)."""
    items = np.asarray(value).ravel().tolist() if not isinstance(value, list | tuple) else value
    return [v if isinstance(v, str) else float(v) for v in items]


def main(argv: list[str]) -> int:
    """Parse ``argv[0]`` with ezc3d, in at most ``argv[1]`` bytes of address space, and
    write its parameters and points to stdout."""
    if len(argv) > 1:  # (never above a limit the parent process already has)
        limit = int(argv[1])
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        if hard != resource.RLIM_INFINITY:
            limit = min(limit, hard)
        if soft != resource.RLIM_INFINITY:
            limit = min(limit, soft)
        resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    try:
        import ezc3d

        c3d = ezc3d.c3d(argv[0])
        point = c3d["parameters"].get("POINT", {})
        params = {name: _plain(point[name]["value"]) for name in PARAMETERS if name in point}
        points = np.asarray(c3d["data"]["points"], dtype=float)
        header = json.dumps(params).encode()
    except Exception as err:  # noqa: BLE001 - every error of ezc3d is one line for the parent
        print(f"{type(err).__name__}: {err}".replace("\n", " "), file=sys.stderr)
        return 2
    out = sys.stdout.buffer
    out.write(header + b"\n")
    np.save(out, points, allow_pickle=False)
    out.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
