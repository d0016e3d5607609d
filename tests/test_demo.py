"""The README's main job runs end to end on the shipped sample."""

from pathlib import Path

from bimadapt.demo import run_demo


def test_the_demo_adapts_the_left_right_specimen_and_writes_a_program_and_a_report(tmp_path):
    summary = run_demo(tmp_path)
    assert summary["valid"] and not summary["refused"], summary["refusals"]
    assert any(p.endswith(".src") for p in summary["krl"])
    html = Path(summary["report"]).read_text()
    assert html.count('src="data:image/png;base64,') == 2
    for name in ("expected_view.png", "joint.csv", "plan.json", "result.3dm", "specimen_butt_joint.result.ifc",
                 "left-right.npz", "left-right.truth.json"):
        assert (tmp_path / name).is_file(), name
