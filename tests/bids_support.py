"""BIDS checks for tests: the official validator (npm ``bids-validator``) and pybids.

The validator is installed by the test set-up (``bash bootstrap.sh test``) under
``.tools/bids``; a missing validator fails the test (nothing is skipped).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

ROOT = Path(__file__).parent.parent
VALIDATOR = ROOT / ".tools" / "bids" / "node_modules" / ".bin" / "bids-validator"


def validate(root: Path) -> dict:
    """The validator's ``issues`` (``errors`` and ``warnings`` lists) for a dataset root."""
    assert VALIDATOR.exists(), f"{VALIDATOR} missing: run `bash bootstrap.sh test`"
    run = subprocess.run([str(VALIDATOR), str(root), "--json"], capture_output=True, text=True,
                         timeout=300)  # fmt: skip
    try:
        report = json.loads(run.stdout)
    except json.JSONDecodeError as err:
        raise AssertionError(f"bids-validator gave no JSON ({err}): {run.stderr[-2000:]}") from None
    return report["issues"]


def _summary(issues: list[dict]) -> list[str]:
    out = []
    for issue in issues:
        files = [(f.get("file") or {}).get("relativePath") for f in issue.get("files", [])]
        out.append(f"{issue['key']}: {issue.get('reason', '')[:120]} {files[:3]}")
    return out


def assert_valid_bids(root: Path) -> dict:
    """Fail unless the validator reports 0 errors; return its issues (warnings allowed)."""
    issues = validate(root)
    assert not issues["errors"], "\n".join(_summary(issues["errors"]))
    return issues


def beh_files(root: Path, **entities) -> list:
    """pybids' behavioural trial files of ``root`` (``BIDSLayout(root, validate=False)``)."""
    import bids

    layout = bids.BIDSLayout(str(root), validate=False)
    return layout.get(suffix="beh", extension=".tsv", datatype="beh", **entities)
