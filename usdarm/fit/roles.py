"""Roles -> joints: the paper's joint roles guessed from common naming conventions, or read from a map.

A joint map (role -> joint path, several roles may share a joint) or a guess (guess_roles: MakeHuman,
Mixamo/HumanIK, Rigify, Unreal). The arm chain is the joints from GH down to RA (twist helpers in
between included).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from .. import tokens
from ..errors import UsdArmError
from .joint_map import read_joint_map

ROLES = tokens.ROLES
ARM_ROLES = ("GH", "UH", "UR", "RA")


@dataclass
class RoleGuess:
    roles: dict[str, str]  # role -> joint path
    side: str  # "L" or "R"
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def sure(self) -> bool:
        return not self.problems


_PREFIXES = re.compile(r"^(mixamorig\d*[:_]|def[-_.]|org[-_.]|cc_base_|bip\d*[ _]|b_|bone_|jnt_|j_)", re.I)
_ROLE_PATTERNS = {
    "SC": [r"clavicle", r"collar(bone)?", r"clav"],
    "SHOULDER": [r"shoulder"],  # MakeHuman: the scapula below the clavicle; Mixamo/HumanIK/Rigify: the clavicle
    "ST": [r"scapula"],
    "GH": [r"upper_?arm", r"uparm", r"humerus", r"arm"],
    "UH": [r"fore_?arm", r"lower_?arm", r"elbow", r"lowarm"],
    "RA": [r"wrist", r"hand", r"carpal"],
    "thorax": [r"spine", r"chest", r"upper_?chest", r"thorax", r"torso", r"back"],
}
_HELPER = re.compile(r"twist|roll|helper|share|adjust|_end$|nub|ik|pole|target|ctrl|mch", re.I)


def split_side(leaf: str) -> tuple[str | None, str]:
    """('L' | 'R' | None, base name lower-case without side, prefixes, separators or .001 copies)."""
    name = _PREFIXES.sub("", leaf)
    name = re.sub(r"[._]\d{3}$", "", name)  # Blender duplicates / Rigify segments: upper_arm.L.001
    side = None
    for word, s in (("left", "L"), ("right", "R")):
        m = re.search(word, name, re.I)
        if m:
            side, name = s, name[: m.start()] + name[m.end():]
            break
    if side is None:
        m = re.search(r"(?:^|[._\-\s])([lr])(?:$|[._\-\s])", name, re.I)
        if m:
            side, name = m.group(1).upper(), name[: m.start()] + name[m.end():]
    if side is None:
        m = re.search(r"[._\-\s]([lr])\d*$", name, re.I)
        if m:
            side, name = m.group(1).upper(), name[: m.start()]
    base = re.sub(r"[\s.\-]", "", name).strip("_").lower()
    return side, base


def _matches(base: str, key: str) -> bool:
    core = re.sub(r"_?\d+$", "", base)
    return any(re.fullmatch(p, core) for p in _ROLE_PATTERNS[key])


def guess_roles(joints: list[str], side: str | None = None) -> RoleGuess:
    """Guess the paper's roles from joint paths (parents are path prefixes, as UsdSkel stores them)."""
    parent = {}
    for j in joints:
        p = j.rsplit("/", 1)[0] if "/" in j else ""
        parent[j] = p if p in joints else ""
    depth = {j: j.count("/") for j in joints}
    info = {j: split_side(j.rsplit("/", 1)[-1]) for j in joints}
    sides = {s for s, _ in info.values() if s}
    problems, notes = [], []
    if side is None:
        side = "L" if "L" in sides or not sides else "R"
        if {"L", "R"} <= sides:
            notes.append("both arms found; rigging the left one (use --side R for the right)")
    side = side.upper()

    def candidates(key, pool=None):
        found = [j for j in (pool or joints) if info[j][0] == side and _matches(info[j][1], key)
                 and not _HELPER.search(j.rsplit("/", 1)[-1])]
        return sorted(found, key=lambda j: depth[j])

    def ancestors(j):
        out = []
        while parent.get(j):
            j = parent[j]
            out.append(j)
        return out

    def descendants(j):
        return [k for k in joints if k.startswith(j + "/")]

    roles: dict[str, str] = {}
    # GH: the most proximal upper-arm joint; everything else hangs off it
    gh = [j for j in candidates("GH") if not _matches(info[j][1], "UH")]
    gh = [j for j in gh if not any(a in gh for a in ancestors(j))]
    if not gh:
        problems.append(f"no upper-arm joint on side {side} (names like upperarm, upper_arm, Arm, humerus)")
        return RoleGuess(roles, side, problems, notes)
    if len(gh) > 1:
        problems.append(f"several upper-arm joints on side {side}: {', '.join(gh)}")
        return RoleGuess(roles, side, problems, notes)
    roles["GH"] = gh[0]
    below = descendants(gh[0])
    uh = candidates("UH", below)
    if not uh:
        problems.append(f"no forearm/elbow joint below {gh[0]}")
    else:
        roles["UH"] = roles["UR"] = uh[0]
        ra = candidates("RA", descendants(uh[0]))
        if not ra:
            problems.append(f"no wrist/hand joint below {uh[0]}")
        else:
            roles["RA"] = ra[0]
    above = ancestors(gh[0])
    sc = [j for j in above if info[j][0] == side and _matches(info[j][1], "SC")]
    shoulder = [j for j in above if info[j][0] == side and _matches(info[j][1], "SHOULDER")]
    scap = [j for j in above if info[j][0] == side and _matches(info[j][1], "ST")]
    if sc:
        roles["SC"] = sc[-1]  # the most proximal
        girdle = [j for j in shoulder + scap if depth[j] > depth[sc[-1]]]
        roles["AC"] = roles["ST"] = girdle[0] if girdle else sc[-1]
        if scap:
            roles["ST"] = scap[0]
    elif shoulder or scap:
        top = sorted(shoulder + scap, key=lambda j: depth[j])[0]
        roles["SC"] = roles["AC"] = roles["ST"] = top
        if scap:
            roles["ST"] = scap[0]
    else:
        problems.append(f"no clavicle/shoulder joint above {gh[0]}")
    if "SC" in roles:
        up = ancestors(roles["SC"])
        spine = [j for j in up if _matches(info[j][1], "thorax")]
        if spine:
            roles["thorax"] = spine[0]
        elif up:
            roles["thorax"] = up[0]
            notes.append(f"thorax: {up[0]} (the clavicle's parent; no spine/chest name found)")
        else:
            problems.append(f"no joint above {roles['SC']} to serve as the thorax")
    return RoleGuess(roles, side, problems, notes)


def complete_roles(roles: dict[str, str]) -> dict[str, str]:
    """Fill roles a guess leaves open from their neighbours (UR from UH, AC/ST from SC)."""
    out = dict(roles)
    out.setdefault("UR", out.get("UH", ""))
    out.setdefault("AC", out.get("SC", ""))
    out.setdefault("ST", out.get("AC", ""))
    return out


def resolve_roles(joints: list[str], joint_map: Path | None, side: str | None, *, file: str | None = None):
    """(roles, side, guessed, notes) from a map or a guess; an unsure guess raises UsdArmError."""
    if joint_map is not None:
        roles = read_joint_map(joint_map, joints)
        if side is None:
            s, _ = split_side(roles["GH"].rsplit("/", 1)[-1])
            side = s or "L"
        return roles, side.upper(), False, []
    guess = guess_roles(joints, side)
    if not guess.sure:
        found = ", ".join(f"{r}={j.rsplit('/', 1)[-1]}" for r, j in guess.roles.items()) or "nothing"
        raise UsdArmError("", "", f"cannot guess the joint roles ({'; '.join(guess.problems)}; found {found}); "
                          "write a --joint-map MAP.json from the roles thorax, SC, AC, ST, GH, UH, UR, RA to joint paths",
                          file=file)
    return complete_roles(guess.roles), guess.side, True, guess.notes
