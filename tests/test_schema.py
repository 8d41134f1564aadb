"""The codeless schema: generated files up to date, types, properties, docs and fallbacks."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from pxr import Usd

import usdarm
from usdarm import tokens

SCHEMAS = Path(__file__).resolve().parent.parent / "schemas"


def test_generated_files_are_not_stale(tmp_path):
    pytest.importorskip("jinja2", reason="usdGenSchema needs jinja2 (in the test extra)")
    subprocess.run([sys.executable, str(SCHEMAS / "generate.py"), str(tmp_path)], check=True, capture_output=True)
    for name in ("generatedSchema.usda", "plugInfo.json"):
        fresh = (tmp_path / name).read_text()
        committed = (SCHEMAS / name).read_text()
        assert fresh == committed, f"schemas/{name} is stale: run `python schemas/generate.py`"


def test_plug_info_has_no_placeholders():
    text = (SCHEMAS / "plugInfo.json").read_text()
    assert "@PLUG_INFO" not in text
    assert '"LibraryPath": ""' in text


def test_schema_path_is_the_plugin_folder():
    assert (usdarm.schema_path() / "plugInfo.json").is_file()
    assert (usdarm.schema_path() / "generatedSchema.usda").is_file()


@pytest.mark.parametrize("type_name", tokens.MUSCLE_TYPES)
def test_concrete_muscle_types_are_registered(type_name):
    definition = Usd.SchemaRegistry().FindConcretePrimDefinition(type_name)
    assert definition is not None
    stage = Usd.Stage.CreateInMemory()
    prim = stage.DefinePrim("/M", type_name)
    assert prim.IsA(Usd.SchemaRegistry.GetTypeFromName(tokens.MUSCLE))
    # the TfType does not stutter (className customData)
    assert not Usd.SchemaRegistry.GetTypeFromName(type_name).typeName.startswith("UsdArmArm")


EXPECTED = {
    tokens.POINT_MUSCLE: {tokens.AXES: (1, 1, 1), tokens.B_DIRECTION: (1, 0, 0), tokens.CENTER_FRACTION: 0.5},
    tokens.SEGMENT_MUSCLE: {tokens.POINTS: None, tokens.RADII: None},
    tokens.TRIANGLE_MUSCLE: {tokens.POINTS: None, tokens.TRIANGLE_INDICES: None, tokens.RADII: None},
}
COMMON = {
    tokens.ORIGIN_JOINT: "",
    tokens.ORIGIN_POINT: (0, 0, 0),
    tokens.INSERTION_JOINT: "",
    tokens.INSERTION_POINT: (0, 0, 0),
    tokens.FIELD_FUNCTION: "wyvill",
    tokens.THRESHOLD: 0.5,
    tokens.INTERPOLATION: "rigidBlend",
    tokens.VOLUME_MODE: "trueVolume",
}


@pytest.mark.parametrize("type_name", tokens.MUSCLE_TYPES)
def test_properties_docs_and_fallbacks(type_name):
    definition = Usd.SchemaRegistry().FindConcretePrimDefinition(type_name)
    expected = {**COMMON, **EXPECTED[type_name]}
    for name, fallback in expected.items():
        prop = definition.GetPropertyDefinition(name)
        assert prop, f"{type_name} lacks {name}"
        doc = prop.GetDocumentation()
        assert len(doc) > 20, f"{type_name}.{name} has no useful doc"
        value = definition.GetAttributeFallbackValue(name)
        if fallback is None:
            assert value is None or len(value) == 0
        elif isinstance(fallback, tuple):
            assert tuple(value) == pytest.approx(fallback)
        else:
            assert value == pytest.approx(fallback) if isinstance(fallback, float) else value == fallback
        # rest data is uniform
        if name != tokens.VOLUME:
            assert prop.GetVariability() == Sdf_uniform()
    assert definition.GetPropertyDefinition(tokens.SKELETON).IsRelationship()
    # the volume is the one time-varying output
    assert definition.GetPropertyDefinition(tokens.VOLUME).GetVariability() != Sdf_uniform()


def Sdf_uniform():
    from pxr import Sdf

    return Sdf.VariabilityUniform


def test_docs_state_units_and_ranges():
    definition = Usd.SchemaRegistry().FindConcretePrimDefinition(tokens.POINT_MUSCLE)
    assert "stage units" in definition.GetPropertyDefinition(tokens.AXES).GetDocumentation()
    assert "> 0" in definition.GetPropertyDefinition(tokens.AXES).GetDocumentation()
    assert "(0, 1)" in definition.GetPropertyDefinition(tokens.THRESHOLD).GetDocumentation()
    seg = Usd.SchemaRegistry().FindConcretePrimDefinition(tokens.SEGMENT_MUSCLE)
    assert "> 0" in seg.GetPropertyDefinition(tokens.RADII).GetDocumentation()


def test_field_function_uses_allowed_tokens():
    definition = Usd.SchemaRegistry().FindConcretePrimDefinition(tokens.POINT_MUSCLE)
    allowed = definition.GetPropertyDefinition(tokens.FIELD_FUNCTION).GetMetadata("allowedTokens")
    assert "wyvill" in list(allowed)
    assert set(tokens.FIELD_FUNCTIONS) == set(allowed)


@pytest.mark.parametrize(
    "api, names",
    [
        (tokens.SKELETON_API, [*tokens.ROLE_ATTRIBUTES.values(), tokens.BINDING_OFFSETS]),
        (tokens.SKIN_API, [tokens.MUSCLES, tokens.ALPHA, tokens.BLEND_BAND, tokens.PROJECTION_TARGET, tokens.WEIGHT_SMOOTHING]),
        (tokens.MUSCLE_PREVIEW_API, [tokens.PREVIEW_MUSCLE]),
    ],
)
def test_api_schemas(api, names):
    definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(api)
    assert definition is not None
    for name in names:
        prop = definition.GetPropertyDefinition(name)
        assert prop and len(prop.GetDocumentation()) > 10, name


def test_schema_loads_in_a_fresh_usd_through_the_plugin_path(tmp_path):
    """What usdview users do: PXR_PLUGINPATH_NAME instead of `import usdarm`."""
    import os

    script = (
        "from pxr import Usd\n"
        "s = Usd.Stage.CreateInMemory()\n"
        "p = s.DefinePrim('/M', 'ArmSegmentMuscle')\n"
        "print(p.GetAttribute('arm:threshold').Get())\n"
    )
    env = {**os.environ, "PXR_PLUGINPATH_NAME": str(usdarm.schema_path())}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "0.5"


def test_import_usdarm_registers_the_schema_without_importing_usd():
    """`import usdarm` and `usdarm --help` load no USD, numba, scipy or scikit-image; a stage opened
    after `import usdarm` still knows the schema (PXR_PLUGINPATH_NAME), and so does one opened in a
    process that imported USD before usdarm (Plug)."""
    heavy = ("pxr", "numba", "scipy", "skimage", "dask", "pyvista", "numpy")
    script = (
        "import sys, usdarm\n"
        f"loaded = [m for m in {heavy!r} if m in sys.modules]\n"
        "assert not loaded, loaded\n"
        "from usdarm import cli\n"
        "try:\n"
        "    cli.main(['--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        f"loaded = [m for m in {heavy!r} if m in sys.modules]\n"
        "assert not loaded, loaded\n"
        "from pxr import Usd\n"
        "stage = Usd.Stage.CreateInMemory()\n"
        "p = stage.DefinePrim('/M', 'ArmSegmentMuscle')\n"
        "print(p.GetAttribute('arm:threshold').Get())\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PXR_PLUGINPATH_NAME"}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "0.5"
    usd_first = "from pxr import Usd\nimport usdarm\n" + script.split("from pxr import Usd\n", 1)[1]
    out = subprocess.run([sys.executable, "-c", usd_first], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "0.5"
