"""JSON inputs of ``usdarm rig`` and ``import-scan``: one reader for a top-level object, and joint maps."""

from __future__ import annotations

import json
from pathlib import Path

from .. import tokens
from ..errors import UsdArmError

ROLES = tokens.ROLES


def read_json_object(path: Path, *, holds: str) -> dict:
    """A JSON file's top-level object; one-line UsdArmError naming the file otherwise."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise UsdArmError("", "", "does not exist", file=str(path)) from None
    except (OSError, ValueError) as exc:
        raise UsdArmError("", "", f"is not valid JSON ({' '.join(str(exc).split())[:120]})", file=str(path)) from None
    if not isinstance(data, dict):
        raise UsdArmError("", "", f"must hold a JSON object {holds}", file=str(path))
    return data


def read_joint_map(path: Path, joints: list[str]) -> dict[str, str]:
    """Read MAP.json (role -> joint path) and check it names roles and joints of the skeleton."""
    data = read_json_object(path, holds="from roles to joint paths")
    roles = {}
    for role, joint in data.items():
        if role not in ROLES:
            raise UsdArmError("", "", f"names role {role!r}; roles: {', '.join(ROLES)}", file=str(path))
        if not isinstance(joint, str) or joint not in joints:
            # accept a joint's leaf name when it is unique
            leaf = [j for j in joints if isinstance(joint, str) and j.rsplit("/", 1)[-1] == joint]
            if len(leaf) != 1:
                raise UsdArmError("", "", f"maps {role} to {joint!r}, which is not a joint of the skeleton", file=str(path))
            joint = leaf[0]
        roles[role] = joint
    missing = [r for r in ROLES if r not in roles]
    if missing:
        raise UsdArmError("", "", f"has no joint for {', '.join(missing)}; every role needs one", file=str(path))
    return roles

