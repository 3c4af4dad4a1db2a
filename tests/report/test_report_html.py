"""report.html and its plots from a real (tiny) study."""

import re

import pytest

from gazeassist.report import plot_gaze_timeline, write_report
from gazeassist.study import StudyConfig, run_study


@pytest.fixture(scope="module")
def study():
    return run_study(StudyConfig(n_users=1, n_trials=1, seed=2))


def test_report_links_only_existing_nonempty_pngs(study, tmp_path):
    path = write_report(study, tmp_path)
    html = path.read_text()
    imgs = re.findall(r"<img src='([^']+)'", html)
    assert {"top_view.png", "gaze_timeline_0.png", "label_accuracy.png", "outcomes.png", "gaze_statistics.png"} <= set(imgs)
    for name in imgs:
        png = (tmp_path / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert "success rate" in html and "teleoperation" in html
    assert "label accuracy" in html


def test_timeline_without_pipeline_uses_true_events(study, tmp_path):
    out = plot_gaze_timeline(study.trials[0], tmp_path / "t.png")
    assert out.stat().st_size > 10_000


def test_report_without_the_analysis_stage(tmp_path):
    """Detection/labeling skipped: task and ground-truth gaze numbers still make a report."""
    st = run_study(StudyConfig(n_users=1, n_trials=1, seed=4, analyse=False))
    assert "label_accuracy" not in st.table and st.analyses == [None]
    html = write_report(st, tmp_path).read_text()
    assert "label_accuracy.png" not in html and "gaze_timeline_0.png" in html
    assert not (tmp_path / "label_accuracy.png").exists()


def test_report_labels_the_configured_share_and_shows_the_measured_statistics(study, tmp_path):
    html = write_report(study, tmp_path).read_text()
    # the simulator's own gaze share is its configuration, not a finding against the thesis
    assert "simulated truth (configured" in html
    assert "measured (detected + labeled)" in html
    assert "Gaze statistics against the thesis" in html and "68.1 ± 2.1 %" in html
