"""Pure array kernels of usdarm: numpy (and numba) in, numpy out; no ``pxr`` import here.

Topic modules:
    fields        field functions C(s) of soft objects and their iso-levels
    primitives    nearest points and summed fields of ellipsoids, segment chains, triangles
    muscles       muscle shapes, following the skeleton, the paper's volume rules
    parameterize  skin / preview-mesh coordinates on a muscle, reconstruction, projection
    volume        polygonization, mesh and true volumes, preview meshes, volume holding
    tolerances    every numerical tolerance of the kernels, in one place
    self_intersect    triangles of a mesh that cross another of its triangles
    surface_distance  signed distance from points to a closed triangle mesh
    contact_skin  per-part rest fields and the contact pass between skin parts (off by default)
"""
