"""Every numerical tolerance of usdarm.kernels, in one place.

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

#: polygonize merges mesh vertices closer than this fraction of a grid cell.
MERGE_REL = 1e-7

