"""The sample's flex variant: the sample arm held at a 90-degree elbow while its biceps flexes.

The skeleton is held at the first time the sample motion flexes the elbow to
usdarm.flex.HELD_FLEXION_DEG (its forearm pronated as the motion has it there), for the
sample's frames 0..48 (2 s at 24 fps); the biceps's arm:activation follows usdarm.flex.flex_curve:
relaxed to frame 6, rising to 1 at frame 24, back to 0 at frame 42, relaxed to the end.
Everything else is the sample as `usdarm sample` writes it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Sdf, Usd

from .. import flex
from ..rig import Rig
from . import motion
from .stage import build_sample


def build_flex_sample(stage: Usd.Stage) -> Usd.Stage:
    """Author the flex variant into an empty stage (its root layer) and return it."""
    build_sample(stage)
    rig = Rig(stage)
    flex.hold_pose(stage, rig, flex.time_at_flexion(rig, flex.HELD_FLEXION_DEG))
    times = np.arange(motion.FIRST_FRAME, motion.LAST_FRAME + 1, dtype=np.float64)
    flex.author_flex(stage, flex.elbow_flexor_paths(rig), times)
    return stage


def write_flex_sample(path: Path) -> Path:
    """Write the flex variant to ``path`` (.usda or .usdc)."""
    layer = Sdf.Layer.CreateNew(str(path))
    build_flex_sample(Usd.Stage.Open(layer))
    layer.Save()
    return Path(path)
