"""Render the muscles and bones alone (no skin) at given frames, side by side: tools/render_muscles.py RIG OUT.png FRAME... [--view V]"""

import argparse
import sys

from pxr import Usd

import usdarm  # noqa: F401
from usdarm import binding, render
from usdarm.evaluate import Evaluator
from usdarm.rig import Rig
from usdarm.show import scene_from_frame


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("rig")
    parser.add_argument("out")
    parser.add_argument("frames", nargs="+", type=float)
    parser.add_argument("--view", default="side")
    parser.add_argument("--size", type=int, default=600)
    args = parser.parse_args(argv)
    bound = binding.bind(Rig(Usd.Stage.Open(args.rig)))
    evaluator = Evaluator(bound)
    scenes = [scene_from_frame(bound, evaluator.evaluate(f), title=f"t={f:g}", skins=False) for f in args.frames]
    render.render_side_by_side(scenes, [f"t={f:g}" for f in args.frames], args.out, view=args.view,
                               window_size=(args.size * len(scenes), args.size))
    print(args.out)


if __name__ == "__main__":
    sys.exit(main())
