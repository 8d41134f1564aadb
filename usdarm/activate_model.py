"""The elbow torque model of `usdarm activate`, its constants and their sources.

The model (one line of rigid-body mechanics per time, at the elbow only):

    tau = I_c alpha + ((c - e) x m (a_c - g)) . n        [N m]

the torque about the elbow e, along its flexion axis n, that the elbow's muscles must supply
to move the forearm and hand (one rigid segment of mass m, centre of mass c, moment of inertia
I_c about c) with its motion (a_c the acceleration of c, alpha the angular acceleration about
n) against gravity g. Flexors (biceps brachii, brachialis, brachioradialis) supply tau > 0 and
get activation tau / FLEXION_STRENGTH; the extensor (triceps brachii) supplies tau < 0 and gets
-tau / EXTENSION_STRENGTH; each clipped to [0, 1]; every other muscle is left as it is.

Sources:
* forearm and hand segment (Winter, "Biomechanics and Motor Control of Human Movement",
  4th ed. 2009, table 4.1, after Dempster 1955): mass 0.022 of the body mass, centre of mass
  0.682 of the way from the elbow axis to the ulnar styloid (the RA joint here), radius of
  gyration about the centre of mass 0.468 of that length;
* maximal isometric elbow torques, adult men: Askew, An, Morrey and Chao 1987 ("Isometric
  elbow strength in normal individuals", Clin. Orthop. Relat. Res. 222:261-266; 104 subjects)
  give extension at 61 % of flexion and men's strength about twice women's; measured flexion
  peaks lie between 51 and 77 N m (Harbo, Brincks and Andersen 2012, Eur. J. Appl. Physiol.
  112:267-275: 50.9 +- 13.6; Frey-Law et al. 2012, J. Appl. Biomech. 28:726-737: 63.0 +- 12.9;
  the Stanford upper-limb model, Holzbaur, Murray and Delp 2005, Ann. Biomed. Eng. 33:829-840,
  is checked against about 77 and 52). The defaults, 70 N m flexion and 45 N m (64 %)
  extension, are round values inside that range; --flexion-strength / --extension-strength
  set a subject's own (a woman's about half).

Holding a bare forearm level takes about 4 % of the flexors' strength, as it does in a real
arm; --hand-load adds a weight held at the wrist. Positions come from the skeleton in stage
units (metersPerUnit), times from timeCodesPerSecond, gravity along minus the stage's up axis;
derivatives are central differences over the evaluated times. The flexion axis n lies across
the humerus and the side the biceps sits on (as usdarm.flex.bend_elbow turns the elbow).
"""

#: Forearm and hand, as fractions of body mass and of elbow-to-wrist length (Winter 2009, table 4.1).
FOREARM_HAND_MASS_FRACTION = 0.022
FOREARM_HAND_COM_FRACTION = 0.682
FOREARM_HAND_GYRATION_FRACTION = 0.468
#: Maximal isometric elbow torques, N m: round values inside the published range for men (see above).
FLEXION_STRENGTH = 70.0
EXTENSION_STRENGTH = 45.0
#: Body mass when none is given, kg.
DEFAULT_BODY_MASS = 70.0
GRAVITY = 9.81  # m / s^2
FLEXOR_NAMES = ("biceps", "brachialis", "brachioradialis")
EXTENSOR_NAMES = ("triceps",)
