"""Binocular vote: per-eye streams outvote a glitch in one stream."""

import numpy as np

from gazeassist.base import GazeSamples
from gazeassist.events import detect_fixations, make_detector
from gazeassist.events.binocular import eye_streams, fuse_votes
from gazeassist.events.postprocess import FIX, NOISE, SAC


def test_fuse_votes_majority_ties_to_world_and_world_noise_wins():
    world = np.array([FIX, SAC, FIX, NOISE, SAC])
    e0 = np.array([SAC, FIX, SAC, FIX, NOISE])
    e1 = np.array([SAC, FIX, NOISE, FIX, NOISE])
    np.testing.assert_array_equal(fuse_votes(world, [e0, e1]), [SAC, FIX, FIX, NOISE, SAC])
    np.testing.assert_array_equal(fuse_votes(world, []), world)


def _binocular(gaze, camera, glitch=None):
    rays = camera.pixels_to_rays(gaze.xy_px)
    extra = {}
    for e in (0, 1):
        r = rays.copy()
        if glitch is not None and e == 0:
            r[glitch] += np.array([0.05, 0.0, 0.0])  # one eye jumps ~3 deg for a few samples
        for k, c in enumerate("xyz"):
            extra[f"gaze_normal{e}_{c}"] = r[:, k]
        extra[f"eye{e}_confidence"] = np.ones(len(gaze))
    return GazeSamples(gaze.timestamp_s, gaze.x_px, gaze.y_px, gaze.confidence, extra)


def test_glitch_in_world_stream_is_outvoted_by_both_eyes(gaze500, camera):
    gaze, truth = gaze500
    # Glitch the world gaze (a spike of 3 samples) inside a long fixation.
    i = int(np.flatnonzero(truth.labels == FIX)[1000])
    x = gaze.x_px.copy()
    x[i : i + 3] += 50.0
    glitched = GazeSamples(gaze.timestamp_s, x, gaze.y_px, gaze.confidence)
    det = make_detector("ivt").fit(glitched, camera)
    mono, _ = det.raw_labels(glitched, camera)
    bino_gaze = _binocular(gaze, camera)
    bino_gaze = GazeSamples(gaze.timestamp_s, x, gaze.y_px, gaze.confidence, bino_gaze.extra)
    bino, _ = det.raw_labels(bino_gaze, camera)
    assert (mono[i - 1 : i + 4] == SAC).any()
    assert (bino[i - 1 : i + 4] == FIX).all()
    # With binocular=False the eyes are ignored.
    off, _ = make_detector("ivt", binocular=False).fit(bino_gaze, camera).raw_labels(bino_gaze, camera)
    np.testing.assert_array_equal(off, mono)
    # The fused labels carry through to the events.
    assert (detect_fixations(bino_gaze, camera, method="ivt").events.event[i : i + 3] == "fixation").all()


def test_eye_streams_from_pixel_columns_and_missing_columns(gaze120, camera):
    gaze, _ = gaze120
    assert eye_streams(gaze, camera, 0.6) == {}
    extra = {"eye1_x_px": gaze.x_px, "eye1_y_px": gaze.y_px}
    g = GazeSamples(gaze.timestamp_s, gaze.x_px, gaze.y_px, gaze.confidence, extra)
    streams = eye_streams(g, camera, 0.6)
    assert list(streams) == ["eye1"]
    rays, valid = streams["eye1"]
    np.testing.assert_allclose(rays[valid], camera.pixels_to_rays(gaze.xy_px)[valid])


def test_ibmm_fits_one_mixture_per_stream(gaze500, camera):
    from gazeassist.events import make_detector

    gaze, _ = gaze500
    det = make_detector("ibmm").fit(_binocular(gaze, camera), camera)
    assert sorted(det.mixtures_) == ["eye0", "eye1", "world"]


def test_each_eye_is_fitted_on_its_own_data_with_a_fit_window(gaze500, camera):
    from gazeassist.events import make_detector

    gaze, _ = gaze500
    g = _binocular(gaze, camera)
    rng = np.random.default_rng(1)
    extra = dict(g.extra)
    for c in "xy":
        extra[f"gaze_normal1_{c}"] = extra[f"gaze_normal1_{c}"] + rng.normal(0, 0.002, len(gaze))  # a noisier eye
    g = GazeSamples(gaze.timestamp_s, gaze.x_px, gaze.y_px, gaze.confidence, extra)
    det = make_detector("ibmm", fit_window_s=10.0).fit(g, camera)
    m = det.mixtures_
    np.testing.assert_allclose(m["eye0"]["means"], m["world"]["means"], rtol=1e-9)  # same rays as the world stream
    assert m["eye1"]["means"][0] > m["eye0"]["means"][0] + 0.1  # its own, noisier velocities


def test_one_row_vote_is_the_batch_vote():
    # Streaming fuses one row at a time with fuse_vote; it must be the rule of fuse_votes.
    import itertools

    from gazeassist.events.binocular import fuse_vote

    codes = (FIX, SAC, NOISE)
    for n_eyes in (0, 1, 2):
        for combo in itertools.product(codes, repeat=n_eyes + 1):
            world, others = combo[0], list(combo[1:])
            batch = fuse_votes(np.array([world]), [np.array([o]) for o in others])[0]
            assert fuse_vote(world, others) == batch, combo
