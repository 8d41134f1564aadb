"""Muscle activation on the stage: arm:activation, read at a time, validated, authored.

arm:activation (schemas/schema.usda) is a float in [0, 1] on every Arm*Muscle, animated with
time samples like any other attribute; its fallback 0 is a relaxed muscle. The rig reads it
at each evaluated time (usdarm.rig.Rig.muscle_activations) and the evaluator shortens the
muscle's belly by activation x arm:maxShortening (usdarm.kernels.contraction).
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np
from pxr import Sdf, Usd

from . import tokens
from .errors import ERROR, Finding


def activation_findings(prim: Usd.Prim) -> list[Finding]:
    """Every authored value of the muscle's arm:activation (default and time samples) that is
    not a finite number in [0, 1], one finding per attribute (the first bad value)."""
    attr = prim.GetAttribute(tokens.ACTIVATION)
    if not attr or not attr.HasAuthoredValue():
        return []
    times = [Usd.TimeCode.Default()] + [Usd.TimeCode(t) for t in attr.GetTimeSamples()]
    for time in times:
        value = attr.Get(time)
        if value is None:
            continue
        value = float(value)
        if not (math.isfinite(value) and 0.0 <= value <= 1.0):
            when = "" if time.IsDefault() else f" at time {time.GetValue():g}"
            return [Finding(ERROR, str(prim.GetPath()), tokens.ACTIVATION, f"is {value}{when}; it must lie in [0, 1]")]
    return []


class MuscleActivations:
    """The arm:activation attributes of a rig's muscles, asked at a time.

    prims: the muscles' prims in the rig's order. ``authored`` is False when no muscle
    authors an activation: every time then reads all zeros without touching the stage.
    """

    def __init__(self, prims: Sequence[Usd.Prim]):
        self.attributes = [p.GetAttribute(tokens.ACTIVATION) for p in prims]
        self.authored = any(a and a.HasAuthoredValue() for a in self.attributes)

    def at(self, time: float) -> np.ndarray:
        """(M,) float64 activations at ``time`` (a time code), 0 where unauthored."""
        values = np.zeros(len(self.attributes))
        if not self.authored:
            return values
        code = Usd.TimeCode(time)
        for m, attr in enumerate(self.attributes):
            value = attr.Get(code) if attr else None
            if value is not None:
                values[m] = float(value)
        return values

    def sample_times(self) -> list[float]:
        """Times of every muscle's authored activation samples, sorted, without repeats."""
        times = {float(t) for a in self.attributes if a for t in a.GetTimeSamples()}
        return sorted(times)


def author_activation(prim: Usd.Prim, samples: Mapping[float, float]) -> None:
    """Write arm:activation time samples {time code: value in [0, 1]} on a muscle prim
    (in the stage's edit target); values outside [0, 1] raise ValueError before any write."""
    bad = [(t, v) for t, v in samples.items() if not (math.isfinite(v) and 0.0 <= v <= 1.0)]
    if bad:
        raise ValueError(f"{prim.GetPath()}: {tokens.ACTIVATION} {bad[0][1]} at time {bad[0][0]:g} is outside [0, 1]")
    attr = prim.GetAttribute(tokens.ACTIVATION)
    if not attr:
        attr = prim.CreateAttribute(tokens.ACTIVATION, Sdf.ValueTypeNames.Float)
    for time, value in sorted(samples.items()):
        attr.Set(float(value), Usd.TimeCode(time))
