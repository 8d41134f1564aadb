"""Regenerate generatedSchema.usda and plugInfo.json from schema.usda.

    python schemas/generate.py [OUTPUT_DIR]

Runs usd-core's own generator (``python -m pxr.Usd.usdGenSchema``, which needs
jinja2) and then fills in the ``@PLUG_INFO_*@`` placeholders it leaves in
plugInfo.json: a codeless, resource-only plugin has no library, and its
resources sit beside plugInfo.json. OUTPUT_DIR defaults to this folder; the
staleness test writes into a temporary folder and compares.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
GENERATED = ("generatedSchema.usda", "plugInfo.json")

# What a resource-only plugin puts where usdGenSchema leaves placeholders.
PLUG_INFO_FILL = {
    "@PLUG_INFO_LIBRARY_PATH@": "",
    "@PLUG_INFO_RESOURCE_PATH@": ".",
    "@PLUG_INFO_ROOT@": ".",
}


def generate(output_dir: Path) -> list[Path]:
    """Generate the schema files into output_dir and return their paths."""
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as work:
        work_dir = Path(work)
        # usdGenSchema reads the schema next to its output; copy so that the
        # source folder is never written when generating elsewhere.
        shutil.copy(HERE / "schema.usda", work_dir / "schema.usda")
        subprocess.run(
            [sys.executable, "-m", "pxr.Usd.usdGenSchema", str(work_dir / "schema.usda"), str(work_dir)],
            check=True,
            capture_output=True,
            text=True,
        )
        plug_info = (work_dir / "plugInfo.json").read_text()
        for placeholder, value in PLUG_INFO_FILL.items():
            plug_info = plug_info.replace(placeholder, value)
        json.loads(_strip_comments(plug_info))  # must still be valid JSON
        (output_dir / "plugInfo.json").write_text(plug_info)
        shutil.copy(work_dir / "generatedSchema.usda", output_dir / "generatedSchema.usda")
    return [output_dir / name for name in GENERATED]


def _strip_comments(text: str) -> str:
    # plugInfo.json allows '#' comment lines, plain JSON does not.
    return "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE
    for path in generate(target):
        print(path)
