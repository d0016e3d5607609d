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


def test_the_demo_runs_on_a_tee_joint_with_the_models_own_sections(tmp_path):
    root = Path(__file__).resolve().parents[1]
    summary = run_demo(tmp_path, model=root / "ifc_samples" / "tee_square.ifc", as_built="door-frame")
    line = next(x for x in summary["lines"] if x.startswith("perceived"))
    usable, total = map(int, line.split()[1].split("/"))
    assert usable >= 0.9 * total, line
    assert (tmp_path / "report.html").is_file()


def test_a_demo_without_a_usable_profile_says_why_instead_of_failing(tmp_path):
    # a tee model scanned over the butt specimen's as-built: nothing there is the designed tee
    root = Path(__file__).resolve().parents[1]
    summary = run_demo(tmp_path, model=root / "ifc_samples" / "tee_square.ifc", as_built="straight")
    line = next(x for x in summary["lines"] if x.startswith("perceived"))
    assert line.startswith("perceived 0/") and "no fit" in line, line
    assert summary["refused"]
