"""Pure array kernels of usdarm: numpy (and numba) in, numpy out; no ``pxr`` import here.

Modules, one line each (data flows roughly top to bottom):
    tolerances      every numerical tolerance of the kernels, in one place
    rotations       minimal and nearest rotations, perpendiculars, normalizing (row vectors)
    meshes          USD-style polygon topology: edges, triangulation, normals, volume, CSR tables
    skinning        linear blend skinning as UsdSkel computes it; rest-space displacement smoothing
    joint_weights   the paper's face-to-joint binding: UsdSkel joint weights from skin polygons
    fields          field functions C(s) of soft objects and their iso-levels
    primitives      nearest points and summed fields of ellipsoids, segment chains, triangles
    muscles         muscle shapes, following the skeleton, the paper's volume rules
    contraction     an active muscle's belly shortened along its line of action and thickened
    parameterize    skin / preview-mesh coordinates on a muscle, reconstruction, projection
    polygonize      marching-cubes mesh of a muscle's iso-surface and the true volume inside it
    lattice_volume  V(s) of a chain or sheet with scaled radii, on the world lattice, no mesh
    fold_relax      untangles a moved preview mesh over f = T where its deformation folded it
    preview         a muscle's constant-topology preview mesh: made at rest, moved per frame
    volume_hold     the radius scale that gives a deformed muscle its rest volume back
    pose_table      a regular grid over a muscle's relative joint poses, multilinear weights
    limb_hold       keeps the upper arm's skin outside the arm's rest volume at deep flexion
    delta_mush      Delta-Mush smoothing of the deformed skin (rest detail in smoothed frames)
    elbow_contact   moves a flexed elbow's forearm skin out of the upper arm's, in order, into a thin layer
    skin_slide      slides the skin over its deformed surface to spread stretch and squash
    dual_quaternion UsdSkel's dual-quaternion skinning (skel:skinningMethod "dualQuaternion")
    blend_shapes    UsdSkel blend shapes: inbetween sub-shape weights, sparse offsets
    self_intersect  triangles of a mesh that cross another of its triangles (a skin quality measure)
    surface_distance signed distance from points to a closed triangle mesh
    contain         a muscle's preview pushed inside the skin where it stands out, its volume held
    tissue          the fatty tissue layer: rest thickness, its spreading and damping of the bulge
"""
