"""usdarm.skin_quality on the built-in sample: what the measures see at rest, at full flexion and
at full abduction, usdarm beside plain LBS: the sample as it is authored (the elbow's contact,
fold limits of 60 / 90 degrees released past 2x), free sliding (no contact, no limit), and the
opt-in variants from free sliding: the fold limit everywhere, with the contact, at the elbow only,
on the contact's region, and the previews kept inside the skin. The bounds are the skin's today
(crossings at frames 24 and 48: the sample 278 and 170, free sliding 492 and 302, LBS 238 and 98);
they catch a skin or a measure that gets worse."""

import numpy as np
import pytest
from pxr import Usd

from usdarm import binding, skin_quality
from usdarm.evaluate import Evaluator
from usdarm.sample_arm import stage as sample
from usdarm.kernels.meshes import closed_mesh_volume
from usdarm.rig import Rig


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    path = tmp_path_factory.mktemp("sample") / "arm.usda"
    sample.write_sample(path)
    bound = binding.bind(Rig(Usd.Stage.Open(str(path))))
    rows = skin_quality.compare(bound, [0.0, 24.0, 48.0], np.array([0.0, 0.0, 1.0]), max_radius=8.0)
    measured = {t: pair for t, pair in zip((0, 24, 48), rows)}
    # free sliding: no contact, no fold limit
    skin = next(s for s in bound.rig.skins if s.settings is not None)
    skin.settings.elbow_contact, skin.settings.slide_fold_limit = "none", 180.0
    skin.settings.elbow_contact_fold_limit, skin.settings.slide_fold_release = 180.0, 0.0
    free = skin_quality.compare(bound, [24.0, 48.0], np.array([0.0, 0.0, 1.0]), max_radius=8.0,
                                evaluator=Evaluator(bound))
    measured.update({("free", t): pair for t, pair in zip((24, 48), free)})
    # from free sliding: sliding's fold limit (arm:slideFoldLimit) at 45 degrees
    skin.settings.slide_fold_limit = 45.0
    limited = skin_quality.compare(bound, [0.0, 24.0, 48.0], np.array([0.0, 0.0, 1.0]), max_radius=8.0,
                                   evaluator=Evaluator(bound))
    measured.update({("fold limit", t): pair for t, pair in zip((0, 24, 48), limited)})
    # and with the elbow's contact (arm:elbowContact forearmYields) as well
    skin.settings.elbow_contact = "forearmYields"
    contact = skin_quality.compare(bound, [0.0, 12.0, 24.0, 48.0], np.array([0.0, 0.0, 1.0]), max_radius=8.0,
                                   evaluator=Evaluator(bound))
    measured.update({("contact", t): pair for t, pair in zip((0, 12, 24, 48), contact)})
    # and with the fold limit held at the elbow only (arm:slideFoldRegion elbow)
    skin.settings.slide_fold_region = "elbow"
    elbow = skin_quality.compare(bound, [24.0, 48.0], np.array([0.0, 0.0, 1.0]), max_radius=8.0,
                                 evaluator=Evaluator(bound))
    measured.update({("elbow", t): pair for t, pair in zip((24, 48), elbow)})
    # and with a limit of 90 degrees held on the skin the contact may move (arm:slideFoldRegion contact)
    skin.settings.slide_fold_region = "contact"
    skin.settings.slide_fold_limit = 90.0
    region = skin_quality.compare(bound, [24.0, 48.0], np.array([0.0, 0.0, 1.0]), max_radius=8.0,
                                  evaluator=Evaluator(bound))
    measured.update({("contact region", t): pair for t, pair in zip((24, 48), region)})
    # and with the muscles' previews kept inside the skin (arm:muscleContainment skin)
    quality = skin_quality.ArmQuality(bound, np.array([0.0, 0.0, 1.0]), max_radius=8.0)
    free = Evaluator(bound)
    skin.settings.muscle_containment = "skin"
    contained = Evaluator(bound)
    for t in (0.0, 24.0, 44.0):
        frames = free.evaluate(t), contained.evaluate(t)
        measured[("contained", int(t))] = frames + tuple(quality.measure(f) for f in frames)
    measured["faces"] = [m.preview_triangles for m in bound.muscles]
    return measured


def test_rest_pose_has_no_crossing_and_every_preview_inside(measured):
    usdarm, lbs = measured[0]
    for m in (usdarm, lbs):
        assert m.crossing == 0
        assert m.preview_out < 0.0
        assert m.volume == pytest.approx(1.0, abs=1e-6)
        assert m.stretch_max == pytest.approx(1.0, abs=1e-4)  # float32 rest points against the float64 bind
        assert m.front == pytest.approx(0.0, abs=1e-6)


def test_full_flexion_measures_the_crease(measured):
    usdarm, lbs = measured[24]
    # LBS folds the crease through itself; usdarm's skin crosses itself too, at most as much as today
    assert 150 <= lbs.crossing <= 300
    assert usdarm.crossing <= 320
    # muscles come out of both skins at the crease, by about 4 cm
    assert 2.0 < lbs.preview_out < 5.0 and usdarm.preview_out < 4.5
    # usdarm's arm stretches less than LBS's, and its biceps side moves out where LBS's moves in
    assert usdarm.stretch_max < lbs.stretch_max and usdarm.stretch_p999 < lbs.stretch_p999
    assert usdarm.front > 0.02 and lbs.front < 0.0
    assert abs(usdarm.volume - 1.0) < 0.03


def test_full_abduction_stays_within_todays_bounds(measured):
    usdarm, lbs = measured[48]
    assert lbs.crossing > 0 and usdarm.crossing <= 200
    assert usdarm.stretch_max < lbs.stretch_max
    assert abs(usdarm.volume - 1.0) < 0.03


def test_the_contact_and_released_fold_limits_cross_fewer_faces_than_free_sliding(measured):
    """The sample as authored (the elbow's contact, fold limits 60 / 90 released past 2x): at full
    flexion 278 crossing faces where free sliding has 492 (LBS 238), at full abduction 170 where
    it has 302 (LBS 98); the stretch below LBS's, the biceps side out as far as free sliding's,
    the volume within 3 % (every edge within 2.5x at every frame: test_sample_arm_stage)."""
    for t in (24, 48):
        usdarm, lbs = measured[t]
        free, _ = measured[("free", t)]
        assert usdarm.crossing <= 0.65 * free.crossing, (t, usdarm.crossing, free.crossing)
        assert usdarm.stretch_max < lbs.stretch_max and usdarm.stretch_p999 < lbs.stretch_p999
        assert abs(usdarm.volume - 1.0) < 0.03
    usdarm, free = measured[24][0], measured[("free", 24)][0]
    assert usdarm.crossing <= 1.25 * measured[24][1].crossing
    assert usdarm.front == pytest.approx(free.front, abs=0.002) and usdarm.front > 0.02


def test_the_fold_limit_keeps_sliding_from_folding_the_crease_through_itself(measured):
    """Free sliding doubles LBS's crossing faces at full flexion (492 vs 238) and triples them at
    full abduction (297 vs 98); with the fold limit they stay within 1.35x LBS's (297 and 113),
    the stretch well below LBS's, the biceps side out, and the rest pose exact."""
    rest, _ = measured[("fold limit", 0)]
    assert rest.crossing == 0 and rest.stretch_max == pytest.approx(1.0, abs=1e-4)
    for t in (24, 48):
        free, lbs = measured[("free", t)]
        limited, _ = measured[("fold limit", t)]
        assert limited.crossing <= 1.35 * lbs.crossing and limited.crossing < 0.7 * free.crossing
        assert limited.stretch_max < 0.6 * lbs.stretch_max and limited.stretch_p999 < 0.8 * lbs.stretch_p999
        assert abs(limited.volume - 1.0) < 0.03
    assert measured[("fold limit", 24)][0].front > 0.02


def test_the_elbow_contact_takes_the_forearm_out_of_the_upper_arm(measured):
    """With the fold limit, the elbow's contact leaves 19 and 46 crossing faces at frames 12 and
    24 (LBS 64 and 238; the fold limit alone 297 at 24), the stretch still below LBS's, the biceps
    side out as much as without it (the upper arm's skin is not moved), the volume within 1.1 %;
    the rest pose is exact, and the abducted frame (the elbow back at rest) is the fold limit's."""
    rest, _ = measured[("contact", 0)]
    assert rest.crossing == 0 and rest.stretch_max == pytest.approx(1.0, abs=1e-4)
    assert rest.volume == pytest.approx(1.0, abs=1e-6)
    for t, most in ((12, 0.5), (24, 0.25)):
        usdarm, lbs = measured[("contact", t)]
        assert usdarm.crossing <= most * lbs.crossing
        assert usdarm.stretch_max < lbs.stretch_max and usdarm.stretch_p999 < lbs.stretch_p999
        assert abs(usdarm.volume - 1.0) < 0.015
    limited, _ = measured[("fold limit", 24)]
    usdarm, _ = measured[("contact", 24)]
    assert usdarm.crossing < 0.25 * limited.crossing
    assert usdarm.front == pytest.approx(limited.front, abs=0.002) and usdarm.front > 0.02
    assert usdarm.preview_out < limited.preview_out
    assert measured[("contact", 48)][0].row() == measured[("fold limit", 48)][0].row()


def test_the_fold_limit_held_at_the_elbow_leaves_the_abducted_arm_to_free_sliding(measured):
    """arm:slideFoldRegion elbow: at full flexion the crease is limited as with the limit
    everywhere (46 crossing faces, LBS 238; stretch below LBS's); at full abduction (the elbow
    back at rest, the contact idle) the skin is free sliding's, measure for measure (302
    crossing faces, the limit everywhere 113, LBS 98)."""
    usdarm, lbs = measured[("elbow", 24)]
    limited, _ = measured[("contact", 24)]
    assert usdarm.crossing <= 0.25 * lbs.crossing and usdarm.crossing <= limited.crossing + 5
    assert usdarm.stretch_max < lbs.stretch_max and usdarm.stretch_p999 < lbs.stretch_p999
    assert usdarm.front == pytest.approx(limited.front, abs=0.002)
    assert measured[("elbow", 48)][0].row() == measured[("free", 48)][0].row()
    assert measured[("elbow", 48)][0].crossing > 2 * measured[("contact", 48)][0].crossing


def test_the_fold_limit_held_on_the_contact_keeps_sliding_from_folding_its_layer(measured):
    """arm:slideFoldRegion contact, a limit of 90 degrees, with the elbow's contact: at full
    flexion the crease crosses fewer faces than LBS (148, LBS 238; without any limit sliding
    folds the contact's compressed layer: 743) and a third of free sliding's (492), its stretch
    below LBS's and the biceps side as free sliding's; at full abduction (the elbow back at
    rest) the skin crosses as free sliding's (302)."""
    usdarm, lbs = measured[("contact region", 24)]
    free, _ = measured[("free", 24)]
    assert usdarm.crossing <= 0.7 * lbs.crossing and usdarm.crossing <= 0.35 * free.crossing
    assert usdarm.stretch_max < lbs.stretch_max and usdarm.stretch_p999 < lbs.stretch_p999
    assert usdarm.front == pytest.approx(free.front, abs=0.002) and usdarm.front > 0.02
    assert abs(usdarm.volume - 1.0) < 0.03
    assert measured[("contact region", 48)][0].crossing == measured[("free", 48)][0].crossing


def test_the_muscles_kept_inside_the_skin(measured):
    """arm:muscleContainment skin (with the contact and its region's limit of 90): at full flexion
    the brachialis and brachioradialis cross the crease's contact surface and the triceps and
    brachioradialis stand past the olecranon's rounded skin (3.3 cm out), and at frame 44 the
    deltoid stands 5.4 cm out of the shoulder; contained, no preview vertex lies outside the skin
    (0.2 mm of allowance for the closest-point search) and each keeps its mesh volume to 5 %
    (the last clamp onto the skin takes what is not given back: the deltoid 4.1 % at frame 44, the
    brachioradialis 2.3 % and the triceps 1.4 % at full flexion; kernels/contain.py).
    The skin itself is the same, and at rest every preview is inside and comes back as given."""
    for t in (0, 24, 44):
        free, contained, free_q, contained_q = measured[("contained", t)]
        for a, b in zip(free.skin_points, contained.skin_points):
            np.testing.assert_array_equal(a, b)
        assert contained_q.preview_out <= 0.02
        for a, b, f in zip(free.muscle_points, contained.muscle_points, measured["faces"]):
            if t == 0:
                np.testing.assert_array_equal(a, b)
            assert closed_mesh_volume(b, f) == pytest.approx(closed_mesh_volume(a, f), rel=0.05)
    assert measured[("contained", 24)][2].preview_out > 2.5
    assert measured[("contained", 44)][2].preview_out > 4.0
