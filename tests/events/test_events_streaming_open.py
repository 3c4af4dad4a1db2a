"""StreamingDetector.open_fixation: the fixation in progress, known before it closes."""

import numpy as np
import pytest

from gazeassist.events import StreamingDetector, make_detector


def opens_and_closed(sd, gaze):
    """Per push: the open fixation after it; and every closed fixation with the push index that closed it."""
    opens, closed = [], []
    for i in range(len(gaze)):
        f = sd.push(gaze.timestamp_s[i], gaze.x_px[i], gaze.y_px[i], gaze.confidence[i])
        closed += [(i, float(s), float(e), float(x), float(y)) for s, e, x, y in zip(f.start_s, f.end_s, f.x_px, f.y_px)]
        opens.append(sd.open_fixation)
    return opens, closed


@pytest.mark.parametrize("method", ["ivt", "ibmm", "idt"])
def test_the_open_fixation_is_the_one_that_closes_and_grows_until_then(method, gaze120, camera):
    gaze, _ = gaze120
    part = gaze.slice(slice(0, 2400))
    det = make_detector(method).fit(part, camera)
    opens, closed = opens_and_closed(StreamingDetector(det, camera), part)
    assert len(closed) > 20
    seen_before_close = 0
    for k, (i, s, e, x, y) in enumerate(closed):
        mine = [o for o in opens[:i] if o is not None and o.start_s == s]
        if not mine:
            continue  # a piece cut at max_duration_s, or one shorter than min_duration_s until it closed
        seen_before_close += 1
        dwell = np.array([o.dwell_s for o in mine])
        assert np.all(np.diff(dwell) >= 0)  # dwell so far only grows
        assert dwell.max() <= e - s + 1e-9  # never longer than the fixation that closes
        assert all(abs(o.dwell_s - (o.end_s - o.start_s)) < 1e-12 for o in mine)
        # at its last sighting its mean position is close to the closed fixation's (the samples so far)
        assert np.hypot(mine[-1].x_px - x, mine[-1].y_px - y) < 15.0
    # most fixations were visible while they lasted (not only after the detector closed them)
    assert seen_before_close > 0.8 * len(closed)


def test_no_open_fixation_before_a_fixation_is_long_enough(gaze120, camera):
    gaze, _ = gaze120
    det = make_detector("ivt").fit(gaze, camera)
    sd = StreamingDetector(det, camera)
    assert sd.open_fixation is None
    for i in range(400):
        sd.push(gaze.timestamp_s[i], gaze.x_px[i], gaze.y_px[i], gaze.confidence[i])
        o = sd.open_fixation
        assert o is None or o.dwell_s >= sd.params.min_duration_s
