"""A coupled scenario as a phase-only thesis example (thesis 6.1.3, DESIGN.md 6).

The scenario file is the one definition of a thesis crowd example: the crowd runs it
with bodies (``synergy simulate``), and ``synergy convergence --thesis-examples``
measures its phase dynamics alone from the same file through :func:`phase_example`.
Examples 1-8 live only in ``scenarios/thesis-N-*.toml`` (:data:`EXAMPLE_SCENARIOS`).
"""

from __future__ import annotations

from synergy_core.crowd.scenario import Scenario, load
from synergy_core.dynamics.thesis_examples import ThesisExample
from synergy_core.errors import ConfigError

#: The scenario file that defines each thesis crowd example (6.1.1-6.1.3), by label.
EXAMPLE_SCENARIOS = {
    "1": "thesis-1-all-to-all-fulfils",
    "2": "thesis-2-all-to-all-violates",
    "3": "thesis-3-all-to-all-negative",
    "4": "thesis-4-chain-fulfils",
    "5": "thesis-5-chain-violates",
    "6": "thesis-6-leader-uncoupled",
    "7": "thesis-7-leader-fulfils",
    "8": "thesis-8-leader-perturbed",
}
#: The scenario that defines thesis example 8 (leader, perturbations).
EXAMPLE_8 = EXAMPLE_SCENARIOS["8"]


def phase_example(scenario: Scenario | str, name: str) -> ThesisExample:
    """The coupling, schedule and perturbations of ``scenario`` as a :class:`ThesisExample`.

    Parameters
    ----------
    scenario : Scenario or str
        A loaded scenario, or a shipped name / TOML path.
    name : str
        The example's label in the table (e.g. ``"8"``).

    Returns
    -------
    ThesisExample
        ``n`` counts the coupled members; a ``leader`` avatar becomes oscillator 0 and
        member ``j`` of ``[coupling] members`` oscillator ``j + 1`` (without a leader,
        ``j``). Perturbations keep their times; ``frequency_scale`` s becomes the
        relative frequency change ``s - 1``.

    Raises
    ------
    ConfigError
        The scenario has no named topology or perturbs an avatar outside the coupling.
    """
    s = load(scenario) if isinstance(scenario, str) else scenario
    c = s.coupling
    if c is None or c["name"] == "custom":
        raise ConfigError(f"{s.source}: [coupling] needs a named topology for a phase example")
    leader = c["leader"] is not None
    index = {int(m): j + int(leader) for j, m in enumerate(c["members"])}
    if leader:
        index[int(c["leader"])] = 0
    perturbations = []
    for p in s.perturbations:
        if p.avatar not in index:
            raise ConfigError(f"{s.source}: [[perturbation]] avatar {p.avatar} is not coupled")
        perturbations.append((p.t_on, p.t_off, index[p.avatar], p.frequency_scale - 1.0))
    schedule = c["graph"].schedule
    return ThesisExample(
        name,
        c["name"],
        len(c["members"]),
        c["k"],
        c["alpha"] if leader else 0.0,
        leader,
        None if schedule is None else tuple(map(tuple, schedule.tolist())),
        tuple(perturbations),
    )


def thesis_crowd_examples() -> tuple[ThesisExample, ...]:
    """Thesis examples 1-8, each read from its scenario file (:data:`EXAMPLE_SCENARIOS`)."""
    return tuple(phase_example(scenario, name) for name, scenario in EXAMPLE_SCENARIOS.items())
