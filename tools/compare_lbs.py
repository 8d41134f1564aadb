"""Render usdarm beside plain LBS (same weights) at given frames: tools/compare_lbs.py RIG.usda OUT_PREFIX FRAME... [--view V]

Run by hand to look at the skin; writes OUT_PREFIX_<frame>.png side-by-side pictures.
"""

import argparse
import sys

from pxr import Usd

import usdarm  # noqa: F401 (registers the schema)
from usdarm import binding, render
from usdarm.evaluate import Evaluator
from usdarm.rig import Rig
from usdarm.show import scene_from_frame


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("rig")
    parser.add_argument("prefix")
    parser.add_argument("frames", nargs="+", type=float)
    parser.add_argument("--view", default="side")
    parser.add_argument("--size", type=int, default=700)
    args = parser.parse_args(argv)
    bound = binding.bind(Rig(Usd.Stage.Open(args.rig)))
    full, lbs = Evaluator(bound), Evaluator(bound, muscles=False)
    for frame in args.frames:
        a = scene_from_frame(bound, full.evaluate(frame), title=f"usdarm t={frame:g}")
        b = scene_from_frame(bound, lbs.evaluate(frame), title=f"LBS t={frame:g}")
        path = f"{args.prefix}_{frame:g}.png"
        render.render_side_by_side([a, b], ["usdarm", "LBS"], path, view=args.view,
                                   window_size=(2 * args.size, args.size))
        print(path)


if __name__ == "__main__":
    sys.exit(main())
