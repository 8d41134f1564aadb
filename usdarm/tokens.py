"""Every USD spelling usdarm uses, in one place.

Python code says ``tokens.ORIGIN_JOINT``; the stage says ``arm:originJoint``.
Nothing else in the package spells a USD type or property name.
"""

# Prim types of the codeless schema (schemas/schema.usda).
MUSCLE = "ArmMuscle"
POINT_MUSCLE = "ArmPointMuscle"
SEGMENT_MUSCLE = "ArmSegmentMuscle"
TRIANGLE_MUSCLE = "ArmTriangleMuscle"
MUSCLE_TYPES = (POINT_MUSCLE, SEGMENT_MUSCLE, TRIANGLE_MUSCLE)

# Applied API schemas.
SKELETON_API = "ArmSkeletonAPI"
SKIN_API = "ArmSkinAPI"
MUSCLE_PREVIEW_API = "ArmMusclePreviewAPI"

# ArmMuscle properties.
SKELETON = "arm:skeleton"
ORIGIN_JOINT = "arm:originJoint"
ORIGIN_POINT = "arm:originPoint"
INSERTION_JOINT = "arm:insertionJoint"
INSERTION_POINT = "arm:insertionPoint"
FIELD_FUNCTION = "arm:fieldFunction"
THRESHOLD = "arm:threshold"
INTERPOLATION = "arm:interpolation"
VOLUME_MODE = "arm:volumeMode"
VOLUME = "arm:volume"
ACTIVATION = "arm:activation"  # time-sampled, [0, 1]
MAX_SHORTENING = "arm:maxShortening"
# ArmPointMuscle
AXES = "arm:axes"
B_DIRECTION = "arm:bDirection"
CENTER_FRACTION = "arm:centerFraction"
# ArmSegmentMuscle / ArmTriangleMuscle
POINTS = "arm:points"
RADII = "arm:radii"
VERTEX_RADII = "arm:vertexRadii"
TRIANGLE_INDICES = "arm:triangleIndices"

# Allowed token values.
FIELD_FUNCTIONS = ("wyvill", "nishimura", "blinn")
INTERPOLATIONS = ("rigidBlend", "translate")
VOLUME_MODES = ("trueVolume", "paperRule")
PROJECTION_TARGETS = ("restValue", "alpha")
LOCAL_DEFORMATIONS = ("bulge", "follow")
LIMB_HOLDS = ("upperArm", "none")
ELBOW_CONTACTS = ("none", "forearmYields")
MUSCLE_CONTAINMENTS = ("none", "skin")
SLIDE_FOLD_REGIONS = ("skin", "elbow", "contact")

# ArmSkeletonAPI: the paper's joint roles -> attribute names.
ROLES = ("thorax", "SC", "AC", "ST", "GH", "UH", "UR", "RA")
ROLE_ATTRIBUTES = {
    "thorax": "arm:thoraxJoint",
    "SC": "arm:scJoint",
    "AC": "arm:acJoint",
    "ST": "arm:stJoint",
    "GH": "arm:ghJoint",
    "UH": "arm:uhJoint",
    "UR": "arm:urJoint",
    "RA": "arm:raJoint",
}
BINDING_OFFSETS = "arm:bindingOffsets"

# ArmSkinAPI
MUSCLES = "arm:muscles"
ALPHA = "arm:alpha"
BLEND_BAND = "arm:blendBand"
PROJECTION_TARGET = "arm:projectionTarget"
WEIGHT_SMOOTHING = "arm:weightSmoothing"
LOCAL_DEFORMATION = "arm:localDeformation"
RELAX_ITERATIONS = "arm:relaxIterations"
SLIDE_ITERATIONS = "arm:slideIterations"
SLIDE_FOLD_LIMIT = "arm:slideFoldLimit"
SLIDE_FOLD_REGION = "arm:slideFoldRegion"
SLIDE_FOLD_RELEASE = "arm:slideFoldRelease"
ELBOW_CONTACT = "arm:elbowContact"
ELBOW_CONTACT_FOLD_LIMIT = "arm:elbowContactFoldLimit"
MUSCLE_CONTAINMENT = "arm:muscleContainment"
LIMB_HOLD = "arm:limbHold"
TISSUE_STIFFNESS_LENGTH = "arm:tissueStiffnessLength"
MUSCLE_REACH = "arm:muscleReach"
# Skin binding primvars written by `usdarm bind` (names without the "primvars:" prefix).
PV_MUSCLE_INDEX = "arm:muscleIndex"
PV_MUSCLE_ELEMENT = "arm:muscleElement"
PV_MUSCLE_COORDS = "arm:muscleCoords"
PV_REST_FIELD = "arm:restField"
PV_LOCAL_WEIGHT = "arm:localWeight"
# (M per vertex) which arm:muscles targets a vertex may bind to; written by `usdarm rig`
PV_MUSCLE_ELIGIBILITY = "arm:muscleEligibility"
# (1 per vertex) the fatty tissue layer's rest thickness, stage units; written by `usdarm rig`
PV_TISSUE_THICKNESS = "arm:tissueThickness"
SKIN_PRIMVARS = (PV_MUSCLE_INDEX, PV_MUSCLE_ELEMENT, PV_MUSCLE_COORDS, PV_REST_FIELD, PV_LOCAL_WEIGHT)

# A muscle's rest preview mesh as `usdarm bind` stores it on the muscle prim (custom, uniform),
# so that a bake reuses it instead of polygonizing again (binding.bind_muscle).
REST_PREVIEW_KEY = "arm:restPreview:key"  # string: preview.preview_key of the shape it was built for
REST_PREVIEW_FACES = "arm:restPreview:faceVertexIndices"  # int[] (3t), triangles
REST_PREVIEW_POINTS = "arm:restPreview:points"  # double3[] rest points, skeleton bind space
REST_PREVIEW_ELEMENTS = "arm:restPreview:elements"  # int[] parameterization element per point
REST_PREVIEW_COORDS = "arm:restPreview:coords"  # double3[] parameterization coordinates per point
REST_PREVIEW_SPACING = "arm:restPreview:spacing"  # double: polygonizing grid cell, stage units
REST_PREVIEW_VOLUME = "arm:restPreview:volume"  # double: closed mesh volume, stage units cubed
REST_PREVIEW_LATTICE_SPACING = "arm:restPreview:latticeSpacing"  # double (chains and sheets only)
REST_PREVIEW_LATTICE_VOLUME = "arm:restPreview:latticeVolume"  # double (chains and sheets only)
REST_PREVIEW_VOLUME_EXPONENT = "arm:restPreview:volumeExponent"  # double (chains and sheets only)

# A muscle's pose table (muscle_tables.MuscleTable) as `usdarm bind --pose-tables` stores it on
# the muscle prim (custom, uniform), so that a bake interpolates it instead of tabulating again.
POSE_TABLE_KEY = "arm:poseTable:key"  # string: muscle_tables.table_key of what the table depends on
POSE_TABLE_CENTER = "arm:poseTable:center"  # double[6]: the grid's origin, pose coordinates
POSE_TABLE_AXES = "arm:poseTable:axes"  # double[] (6k): the grid's k orthonormal axes
POSE_TABLE_LOW = "arm:poseTable:low"  # double[k]: first node along each axis
POSE_TABLE_STEP = "arm:poseTable:step"  # double[k]: node spacing along each axis
POSE_TABLE_COUNTS = "arm:poseTable:counts"  # int[k]: nodes along each axis
POSE_TABLE_RESIDUAL = "arm:poseTable:residual"  # double: largest distance off the axes' subspace covered
POSE_TABLE_PIVOT = "arm:poseTable:pivot"  # double3: the pivot of the pose coordinates, origin frame
POSE_TABLE_LENGTH = "arm:poseTable:length"  # double: the displacement coordinates' unit, stage units
POSE_TABLE_VOLUME_MODE = "arm:poseTable:volumeMode"  # token: the arm:volumeMode the states were held with
POSE_TABLE_SCALES = "arm:poseTable:scales"  # double[nodes]: radius scale of the held shape per node
POSE_TABLE_VOLUMES = "arm:poseTable:volumes"  # float[nodes]: held volume per node, stage units cubed
POSE_TABLE_PAPER_VOLUMES = "arm:poseTable:paperVolumes"  # float[nodes]: the paper rule's volume per node
POSE_TABLE_OFFSETS = "arm:poseTable:offsets"  # int[] (nodes * v * 3): preview offsets / offsetScale, |.| <= 32767
POSE_TABLE_OFFSET_SCALE = "arm:poseTable:offsetScale"  # double: stage units per offsets step

# ArmMusclePreviewAPI
PREVIEW_MUSCLE = "arm:muscle"

# Layer metadata.
CREATOR = "usdarm"
