"""Building the ``synergy`` parser (``synergy --help``) imports no heavy library (issue 15).

Every subcommand's ``register(subparsers)`` imports what its command needs inside the
command function, so the parser of all installed commands loads without SciPy,
scikit-learn, pandas, numba, PsychoPy or pyrender.
"""

import subprocess
import sys

HEAVY = ("sklearn", "scipy", "pandas", "numba", "psychopy", "pyrender", "statsmodels")

CODE = (
    "import sys, synergy_core.cli; p = synergy_core.cli.build_parser(); "
    "sub = next(a for a in p._actions if a.dest == 'command'); "
    "bench = next(a for a in sub.choices['bench']._actions if a.dest == 'benchmark'); "
    f"heavy = sorted({{m for m in sys.modules if m.split('.')[0] in {HEAVY!r}}}); "
    "print(sorted(sub.choices)); print(sorted(bench.choices)); print(heavy)"
)


def test_building_the_parser_loads_no_heavy_library():
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, check=True)
    commands, benchmarks, heavy = out.stdout.strip().splitlines()
    assert heavy == "[]", f"building the parser imported {heavy}"
    for name in ("analyze", "convergence", "experiment", "simulate", "stimuli", "synthesize"):
        assert repr(name) in commands
    for name in ("bvh", "crowd", "learn", "render", "synth"):
        assert repr(name) in benchmarks


def test_help_names_every_command_as_available():
    code = "import synergy_core.cli as cli; cli.main(['--help'])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "unavailable" not in out.stdout, out.stdout
    for name in ("analyze", "convergence", "simulate", "stimuli"):
        assert name in out.stdout


def test_building_the_parser_loads_no_renderer_module():
    """``synergy bench render`` registers without its renderer (stimuli.bench_render)."""
    code = (
        "import sys, synergy_core.cli; synergy_core.cli.build_parser(); "
        "print(sorted(m for m in sys.modules if m in {'stimuli.bench_render', "
        "'stimuli.render', 'stimuli.figures', 'stimuli.puppet', 'stimuli.skin'}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout
