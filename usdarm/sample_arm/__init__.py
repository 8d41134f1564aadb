"""The built-in sample arm: skeleton, skin, muscles and animation as plain numpy data.

Modules: skeleton (joints, bind pose, binding offsets), motion (the animation), muscles (the
ellipsoids and chains, binding thresholds, ``MUSCLES``), sheets (the three sheet muscles laid
under the skin), skin (the implicit skin and its mesh), stage (authoring all of it as a USD
stage through usdarm.authoring: ``build_sample``, ``write_sample``), flex (the flex variant: the
elbow held at 90 degrees while the biceps activates 0 -> 1 -> 0, ``write_flex_sample``).

All but stage are pure numpy (no ``pxr``). The sample is the embedded default input of every
command, so it is built to look like an arm and to be anatomically sensible (Min et al. 2000;
docs/DESIGN.md sections 2-4).

Conventions (docs/CONTRACTS.md)
-------------------------------
* Units: centimetres (``METERS_PER_UNIT = 0.01``). Y up, the character faces +Z, its LEFT arm is on
  the +X side. An adult of about 175 cm: the sternal notch is at y = 143, the shoulder joint (GH)
  at y = 141, the wrist at y ~ 87, the fingertips at y ~ 69.
* 4x4 transforms are row-vector matrices, ``p' = [p, 1] @ M`` (translation in the last row), as
  in USD / Gf. Rows 0-2 of a joint's world matrix are its local X, Y, Z axes in world space.
* Quaternions are (w, x, y, z) and mean what ``Gf.Quatd`` means: ``Gf.Matrix4d().SetRotate(q)``
  is the row-vector matrix ``usdarm.kernels.rotations.quat_to_matrix(q)``.
* Times are USD time codes (frames) at ``FPS = 24``.

What is here
------------
``skeleton.JOINTS``, ``JOINT_PATHS``, ``JOINT_ROLES``, ``PARENTS``  the skeleton (parent before child)
``skeleton.bind_transforms()``, ``rest_local_transforms()``        (J, 4, 4) world / local bind matrices
``motion.animation()``, ``local_transforms_at(frame)``             the sample motion (frames 0..48)
``skin.skin_mesh(resolution)``                                     closed triangle skin (points, counts, indices)
``muscles.MUSCLES``                                                seven muscles (SampleMuscle: a MuscleSpec and its roles)
``skeleton.BINDING_OFFSETS``, ``binding_offsets()``, ``muscles.ALPHA``  skin binding settings

Joint local axes (the same at every joint's bind pose; see ``bind_transforms``)
-------------------------------------------------------------------------------
* Thorax, SC, AC, ST: aligned with the world: +X lateral (left), +Y up, +Z anterior.
  A positive rotation about local +Z ELEVATES the clavicle (SC) / UPWARD-ROTATES the scapula (ST)
  (the lateral end goes up); about +Y retracts (lateral end goes back); about +X is the
  clavicle's axial rotation.
* GH, UH, UR, RA (the arm): +Y along the bone, pointing distally (down the arm, the bind
  abduction included); +Z anterior (world +Z, the arm lies in a frontal plane); +X = Y x Z points
  medially (and slightly up). Positive rotation about local +X is FLEXION (the distal end swings
  forward: shoulder flexion at GH, elbow flexion at UH, wrist flexion at RA); about local +Z is
  ABDUCTION (the arm swings out and up sideways, for this left arm); about local +Y is INTERNAL
  rotation at GH and PRONATION at UR (the palm, facing the thigh at bind, turns to face backward).
  All abduction axes (SC, ST, GH local Z) are parallel to world Z at bind, so the shoulder
  girdle's rotations and the gleno-humeral one add up in the frontal plane.
"""
