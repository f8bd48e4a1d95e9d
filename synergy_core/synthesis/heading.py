"""Each synthesised gait style turns as its recording does (DESIGN.md 3, 4).

Foot-planted propagation turns the body with the stance foot while it is flat on
the floor, so the heading integrates the yaw the stance foot makes in the heading
frame. The synthesised angles differ slightly from the recorded ones (the model
explains most, not all, of the variance), and that small yaw error, integrated over
every stance, makes a synthesised style turn at a rate its recording does not:
the straight walk of the default model turned by 9.3 deg/s where the recorded clip
turns by 2.1 deg/s.

The heading bias of a style is measured once per model, mapping and step (one
avatar per style, its own last two gait cycles on the limit cycle) and removed:
``heading' += (rate_target - rate_synthesised)`` at the style's gait frequency (a
faster or slower gait keeps its turn per cycle). Target rates come from the cycle
table the model was learned from (provenance ``style_labels`` and
``turn_rate_deg_s``): turning styles turn at their recorded rate; every other
labelled gait style (straight, run, ...) at 0, since its recorded heading wander
is not part of the style. Styles without a label are left as they are.
"""

from __future__ import annotations

import weakref

import numpy as np

#: Gait labels whose recorded turning is part of the style.
TURNING_LABELS = ("turn-left", "turn-right")

#: id(model) -> {key: bias}; an entry is dropped when its model is garbage-collected.
_CACHE: dict[int, dict] = {}


def _mapping_key(mapping) -> tuple:
    """The hyper-parameters that determine a fitted mapping of a model's sources."""
    return (
        mapping.zeta_ratio, mapping.a, mapping.C, mapping.epsilon, mapping.gamma,
        mapping.n_theta, mapping.n_r, tuple(mapping.r_range),
    )


def _model_cache(model) -> dict:
    """This process's measurements for one model object (dropped with the model)."""
    if id(model) not in _CACHE:
        _CACHE[id(model)] = {}
        weakref.finalize(model, _CACHE.pop, id(model), None)
    return _CACHE[id(model)]


def target_turn_rates(model) -> np.ndarray:
    """Turning rate each style should have, rad/s (positive: left), NaN where unknown.

    Returns
    -------
    ndarray, shape (S,)
    """
    labels = model.style_labels
    rates = model.provenance.get("turn_rate_deg_s", {})
    out = np.full(len(model.styles), np.nan)
    for s, style in enumerate(model.styles):
        label = labels.get(style)
        if label is None:
            continue
        if label in TURNING_LABELS:
            if style in rates:
                out[s] = np.radians(float(rates[style]))
        else:
            out[s] = 0.0
    return out


def heading_bias(generator_class, model, mapping, dt: float, k: float) -> np.ndarray:
    """Heading rate (rad/s, shape (S,)) that makes each style turn at its target rate.

    Zero for styles without a target. Measured with ``generator_class``
    (:class:`~synergy_core.synthesis.generator.OnlineGenerator`) once per (model,
    mapping parameters, dt, k) and cached.
    """
    key = ("bias", _mapping_key(mapping), float(dt), float(k))
    per_model = _model_cache(model)
    if key in per_model:
        return per_model[key]
    target = target_turn_rates(model)
    bias = np.zeros(len(model.styles))
    walk = np.flatnonzero(np.isfinite(target))
    if len(walk):
        styles = [model.styles[s] for s in walk]
        gen = generator_class(
            model, len(walk), styles, dt, k=k, mapping=mapping, correct_heading=False
        )
        period = np.asarray(model.period_s, float)[walk]
        n = int(np.ceil(3 * period.max() / dt))
        heading = np.empty((n, len(walk)))
        for f in range(n):
            gen.step()
            heading[f] = gen.planter.heading
        t = np.arange(1, n + 1) * dt
        for i in range(len(walk)):
            before = np.interp(t[-1] - 2 * period[i], t, heading[:, i])
            bias[walk[i]] = target[walk[i]] - (heading[-1, i] - before) / (2 * period[i])
    per_model[key] = bias
    return bias


#: Morph weights at which :func:`turning_curve` measures the turning rate.
MORPH_ETAS = np.linspace(0.0, 1.0, 11)


def turning_curve(
    generator_class, model, mapping, dt: float, k: float, straight: str, turn: str
) -> tuple[np.ndarray, np.ndarray]:
    """Heading rate (rad/s) and walking speed (m/s) of the morph ``straight -> turn``.

    Both of shape ``MORPH_ETAS.shape``. Interpolating the style parameters does not
    interpolate the turning: on the default model the morph towards the right turn
    turns left for eta in 0.1-0.4, and the turning walks are slower than the straight
    one. A crowd reads the rate and speed its morph weight gives from these curves (one
    avatar per weight, on the limit cycle, with the heading correction; measured over
    two gait cycles after one; cached).
    """
    key = ("turning", straight, turn, _mapping_key(mapping), float(dt), float(k))
    per_model = _model_cache(model)
    if key not in per_model:
        gen = generator_class(model, len(MORPH_ETAS), straight, dt, k=k, mapping=mapping)
        gen.set_morph(straight, turn, MORPH_ETAS)
        pair = [model.style_index(straight), model.style_index(turn)]
        period = float(np.max(np.asarray(model.period_s)[pair]))
        n0, n = int(round(period / dt)), int(round(3 * period / dt))
        path = np.zeros(len(MORPH_ETAS))
        for f in range(n):
            before = gen.planter.translation[:, [0, 2]].copy()
            gen.step()
            if f == n0 - 1:
                start = gen.planter.heading.copy()
            if f >= n0:
                path += np.linalg.norm(gen.planter.translation[:, [0, 2]] - before, axis=1)
        seconds = (n - n0) * dt
        per_model[key] = ((gen.planter.heading - start) / seconds, path / seconds)
    return per_model[key]
