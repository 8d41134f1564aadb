"""Every numerical tolerance of usdarm.kernels (and the few the evaluator applies to kernel
results), in one place.

Lengths are relative (dimensionless) unless the name says otherwise, so the kernels behave the
same in centimetres and in metres.
"""

#: A segment or triangle is degenerate when its squared length (area) is below this fraction of
#: the square of its longest edge: its nearest-point query then falls back to its edges / ends.
DEGENERATE_REL = 1e-12

#: Two unit vectors with a . b < -1 + this count as opposite: minimal_rotation then turns by a
#: half turn about a fixed perpendicular (the a x b axis is lost to rounding there).
ANTIPARALLEL_EPS = 1e-12

#: Absolute tolerance on s_T when a level distance C(s_T) = T is found by root finding.
LEVEL_XTOL = 1e-15

#: project_to_level leaves a point where |grad f| * support < this: a zero gradient (outside the
#: support, or at a critical point of the field) gives no direction to move along.
GRADIENT_EPS = 1e-12

#: Default Newton iterations of project_to_level, step halvings per iteration when the residual
#: grows, and the residual |f - target| under which a point counts as converged.
PROJECT_ITERATIONS = 8
PROJECT_HALVINGS = 5
PROJECT_RESIDUAL = 1e-12

#: One Newton step of project_to_level moves at most this fraction of the shape's smallest
#: support radius (a damping that keeps a far-off start from jumping across the muscle).
PROJECT_MAX_STEP = 0.5

#: The paper's volume rules divide by deformed lengths and areas: they are floored at this
#: fraction of their rest value so that a collapsed segment or triangle gives a finite radius.
COLLAPSE_FLOOR_REL = 1e-6

#: hold_volume stops when |V / V_rest - 1| is below this (the product asks for 0.1 %).
VOLUME_RTOL = 1e-4
#: ... or after this many volume evaluations.
VOLUME_MAX_EVALUATIONS = 24

#: Two joints closer than this fraction of the skeleton's extent (at least 1 stage unit) are one
#: point: no bone between them for the limb hold to hold the skin about.
COINCIDENT_JOINTS_REL = 1e-9

#: polygonize merges mesh vertices closer than this fraction of a grid cell.
MERGE_REL = 1e-7

#: LatticeVolume.volume accepts scales up to its reach times 1 + this (a reach computed from
#: the same numbers in another order).
SCALE_SLACK_REL = 1e-12
#: A lattice cell's plane term c + n_z k is taken as constant in k where |n_z| (stage units per
#: cell) is at most this: the triangle's plane is parallel to the z axis there.
PLANE_SLOPE_EPS = 1e-12

#: A 4x4 skinning transform counts as rigid for DeltaMush's restriction when its 3x3 part is
#: orthonormal to this (|R R^T - I| entrywise) with a positive determinant and its last column
#: is (0, 0, 0, 1): Delta-Mush of a region it moves is then the region moved, to about this
#: times the rest detail's size. Transforms from float32 animation data (UsdSkel's quaternions)
#: are orthonormal to ~3e-8 only; the bake writes float32 points (2^-24 relative).
RIGID_TOLERANCE = 1e-6

#: skin_normals_lbs divides a blended normal by max(length, this), as GfVec3f::GetNormalized
#: does, so a zero normal stays zero.
NORMAL_MIN_LENGTH = 1e-10

#: FoldRelax compares face areas (|cross|, stage units squared) floored at this, so a face
#: collapsed to zero area has a finite log area ratio.
AREA_FLOOR = 1e-300

#: LimbHold: depths (fractions of the local radius) at most this count as none -- the round-off
#: of the inverse transform at rest and under rigid motion, so those give back the input exactly.
LIMB_REST_SLACK = 1e-9
#: LimbHold's height field: a triangle's (s, theta) range is widened by this fraction of a
#: sample step before the samples it covers are listed (a corner exactly on a sample counts).
LIMB_SAMPLE_SLACK = 1e-9
#: ... a ray meets a triangle when its barycentric coordinates are >= -this (rays through an
#: edge or a corner hit one of the triangles sharing it) ...
LIMB_BARYCENTRIC_SLACK = 1e-9
#: ... and the ray is not parallel to it: |det| (stage units cubed) above this.
LIMB_PARALLEL_DET = 1e-300

#: Skin sliding's squared in-band test (_surely_in_band) narrows the band by this relative
#: margin: far above its few roundings (about 1e-15 relative), far below any length that matters.
SLIDE_SQUARED_MARGIN = 1e-9
#: ... and leaves rest lengths whose square is outside (this, 1 / this), not a normal float
#: with room for the band's factors, to the exact test.
SLIDE_TINY_SQUARE = 1e-280

#: Skin sliding's band: an edge within [rest / SLIDE_BAND, rest * SLIDE_BAND] exerts no force
#: (kernels/skin_slide.py). Here so that authoring validates arm:slideFoldRelease against it
#: without importing the kernel.
SLIDE_BAND = 1.3
