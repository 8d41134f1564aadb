"""The skin settings the by-hand tools (skin_report, rig_report, render_crease) evaluate a rig with
instead of the ones it authors: --slide-fold-limit, --slide-fold-region, --slide-fold-release,
--elbow-contact, --elbow-contact-fold-limit and --muscle-containment.

    add_arguments(parser)        the six options
    apply(args, settings)        each one given set on an authoring.SkinSettings
"""

from __future__ import annotations

import argparse

from usdarm import tokens


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--slide-fold-limit", type=float, help="arm:slideFoldLimit to evaluate with (degrees)")
    parser.add_argument("--slide-fold-region", choices=tokens.SLIDE_FOLD_REGIONS,
                        help="arm:slideFoldRegion to evaluate with")
    parser.add_argument("--slide-fold-release", type=float,
                        help="arm:slideFoldRelease to evaluate with (edge length ratio; 0: never)")
    parser.add_argument("--elbow-contact", choices=tokens.ELBOW_CONTACTS, help="arm:elbowContact to evaluate with")
    parser.add_argument("--elbow-contact-fold-limit", type=float,
                        help="arm:elbowContactFoldLimit to evaluate with (degrees)")
    parser.add_argument("--muscle-containment", choices=tokens.MUSCLE_CONTAINMENTS,
                        help="arm:muscleContainment to evaluate with")


def apply(args: argparse.Namespace, settings) -> None:
    for name in ("slide_fold_limit", "slide_fold_region", "slide_fold_release", "elbow_contact",
                 "elbow_contact_fold_limit", "muscle_containment"):
        value = getattr(args, name)
        if value is not None:
            setattr(settings, name, value)
