"""The gates that protect the robot and the user's files, end to end: command line -> exit code ->
what is (not) on disk. Issue 14: typed refusals, validation in adapt, no verdict without a
measurement, no stale or half-written output folders, one writer per folder, inputs never replaced,
exit codes and one-line messages."""

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bimadapt.cli import main
from bimadapt.sense.scanfile import Scan, read_scan, write_scan

ROOT = Path(__file__).resolve().parents[1]
SPECIMEN = ROOT / "ifc_samples" / "specimen_butt_joint.ifc"
SPECIMEN_USD = ROOT / "usd_scenes" / "specimen_butt_joint.usda"
TEE_USD = ROOT / "usd_scenes" / "tee_bevel.usda"


def _programs(folder: Path) -> list:
    return sorted(folder.glob("*.src")) + sorted(folder.glob("*.dat"))


def _one_line_error(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _specimen_model(path: Path, **joint_over) -> Path:
    """The specimen written as IFC with joint fields replaced (helpers_models.specimen_joint)."""
    from helpers_models import specimen_design, specimen_joint

    from bimadapt.model.ifc import write_ifc

    fill_over = joint_over.pop("fill", {})
    dispenser_over = fill_over.pop("dispenser", {})
    joint = specimen_joint(**joint_over)
    fill = replace(joint.fill, dispenser=replace(joint.fill.dispenser, **dispenser_over), **fill_over)
    els, joints = specimen_design(replace(joint, fill=fill))
    if joint_over.get("workpiece_b") == "A":
        joints = [replace(joints[0], workpiece_b="A")]
    write_ifc(path, "specimen", els, joints)
    return path


def _scan_of(model: Path, scan: Path, out: Path) -> Path:
    """``scan`` recorded as taken of ``model``'s only joint (its record names the model and joint)."""
    from dataclasses import replace as _replace

    from bimadapt.model import load_model
    from bimadapt.sense.scanfile import joint_record

    s = read_scan(scan)
    write_scan(_replace(s, meta={**s.meta, **joint_record(model, load_model(model).only_joint().id)}), out)
    return out


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    """A straight-specimen scan every 5 mm (21 profiles), realistic."""
    out = tmp_path_factory.mktemp("scan") / "straight.npz"
    assert main(["simulate", str(SPECIMEN), "--as-built", "straight", "--step", "5", "--condition", "realistic",
                 "-o", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def earlier_run(scan, tmp_path_factory):
    """A complete earlier run with a program (the folder later runs write into)."""
    out = tmp_path_factory.mktemp("earlier") / "run"
    assert main(["adapt", str(SPECIMEN), "--scan", str(scan), "--out", str(out)]) == 0
    assert _programs(out)
    return out


def _copy_run(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def _snapshot(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


# 1. typed refusals -------------------------------------------------------------------------------

def test_refusing_a_gap_wider_than_the_nozzle_writes_no_program(scan, earlier_run, tmp_path, capsys):
    model = _specimen_model(tmp_path / "nozzle3.ifc", fill={"dispenser": {"nozzle_outer_width_mm": 3.0}})
    scan = _scan_of(model, scan, tmp_path / "nozzle3_scan.npz")
    out = _copy_run(earlier_run, tmp_path / "run")  # 5. an earlier program there must not stay
    capsys.readouterr()
    assert main(["adapt", str(model), "--scan", str(scan), "--out", str(out)]) == 1
    text = capsys.readouterr().out
    assert "refused [gap-too-wide]" in text
    assert not _programs(out)
    plan = json.loads((out / "plan.json").read_text())
    assert plan["refused"] and "gap-too-wide" in plan["refusal_codes"]
    wide = [w for w in plan["waypoints"] if "gap-too-wide" in w["reason_codes"]]
    assert not any(w["ok"] for w in plan["waypoints"]) and len(wide) >= len(plan["waypoints"]) // 2
    report = (out / "report.html").read_text()
    assert "REFUSED: no robot program" in report and "program written" not in report


def test_the_refusal_codes_come_from_the_plan_not_from_its_text(scan):
    from bimadapt.model import load_model
    from bimadapt.pipeline import perceive, plan, refusals_of
    from bimadapt.plan.refusal import RefusalCode

    scene = load_model(SPECIMEN)
    joint = scene.only_joint()
    narrow = replace(joint, fill=replace(joint.fill, dispenser=replace(joint.fill.dispenser, nozzle_outer_width_mm=3.0)))
    pj = perceive(scene, narrow, read_scan(scan))
    fp = plan(pj, narrow)
    assert not fp.ok.any() and sum(RefusalCode.GAP_TOO_WIDE in c for c in fp.reason_codes) >= fp.n // 2
    # the same plan with its messages reworded still refuses: the gate reads the codes
    reworded = replace(fp, reasons=tuple("x" for _ in fp.reasons))
    codes = {r.code for r in refusals_of(pj, reworded, narrow)}
    assert RefusalCode.GAP_TOO_WIDE in codes and RefusalCode.NOTHING_TO_FILL in codes


def test_a_refusal_is_text_with_a_code_that_survives_pickling():
    import pickle

    from bimadapt.plan.refusal import Refusal, RefusalCode

    r = Refusal(RefusalCode.COVERAGE, "the plan covers 30 %", [1, 2])
    back = pickle.loads(pickle.dumps(r))
    assert back == "the plan covers 30 %" and back.code is RefusalCode.COVERAGE and back.waypoints == (1, 2)
    assert json.loads(json.dumps([r])) == ["the plan covers 30 %"]


def test_refusing_the_tee_bevel_with_a_door_frame_as_built_writes_no_program(tmp_path, capsys):
    scan = tmp_path / "tee.npz"
    assert main(["simulate", str(TEE_USD), "--as-built", "door-frame", "--condition", "realistic", "--step", "10",
                 "-o", str(scan)]) == 0
    out = tmp_path / "tee"
    assert main(["adapt", str(TEE_USD), "--scan", str(scan), "--out", str(out)]) == 1
    assert "gap-too-wide" in json.loads((out / "plan.json").read_text())["refusal_codes"]
    assert not _programs(out)
    r = subprocess.run([sys.executable, "-m", "bimadapt.cli", "adapt", str(TEE_USD), "--scan", str(scan),
                        "--out", str(tmp_path / "tee2")], capture_output=True, text=True)
    assert r.returncode == 1 and "Traceback" not in r.stderr and not _programs(tmp_path / "tee2")


# 2. adapt validates the joint it uses --------------------------------------------------------------

@pytest.mark.parametrize("over, names, also_validate", [
    ({"workpiece_b": "A"}, "same element", True),
    ({"fill": {"dispenser": {"flowrate_mm3_s": -239.0}}}, "FlowRate", True),
    ({"fill": {"dispenser": {"flowrate_mm3_s": 0.0}}}, "FlowRate", False),
    ({"fill": {"specific_volume_mm3_g": 0.0}}, "SpecificVolume", True),
    ({"gap_width_mm": 0.0}, "GapWidth", True),
    ({"gap_width_mm": -4.0}, "GapWidth", False),
    ({"gap_width_mm": 1e300}, "GapWidth", False),
    ({"gap_depth_mm": 0.0}, "GapDepth", False),
    ({"corners": np.array([[-2.0, 0.0], [-2.0, -15.0], [1e300, 0.0], [2.0, -15.0]])}, "CornerP3", False),
])
def test_adapting_a_joint_that_fails_validation_writes_nothing(over, names, also_validate, scan, tmp_path, capsys):
    model = _specimen_model(tmp_path / "bad.ifc", **over)
    out = tmp_path / "out"
    assert main(["adapt", str(model), "--scan", str(scan), "--out", str(out)]) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert names in line and "bad.ifc" in line
    assert not out.exists()
    if not also_validate:
        return
    # validate lists the same problem: INVALID, exit 1 (README), no traceback
    assert main(["validate", str(model)]) == 1
    assert names in capsys.readouterr().out


def _usd_variant(tmp_path, name, old, new):
    text = SPECIMEN_USD.read_text()
    assert old in text
    p = tmp_path / name
    p.write_text(text.replace(old, new))
    return p


@pytest.mark.parametrize("name, old, new, says", [
    ("ab.usda", "workpieceB = </World/Workpieces/specimen_block_b/Body>",
     "workpieceB = </World/Workpieces/specimen_block_a/Body>", "same element"),
    ("missing.usda", "workpieceB = </World/Workpieces/specimen_block_b/Body>", "workpieceB = </World/Nothing/Body>",
     "/World/Nothing/Body"),
    ("mpu0.usda", "metersPerUnit = 0.001", "metersPerUnit = 0", "metersPerUnit 0"),
])
def test_a_usd_joint_that_fails_validation_is_named_and_refused(name, old, new, says, scan, tmp_path, capsys):
    model = _usd_variant(tmp_path, name, old, new)
    assert main(["adapt", str(model), "--scan", str(scan), "--out", str(tmp_path / "out")]) == 2
    assert says in _one_line_error(capsys.readouterr().err)
    assert not (tmp_path / "out").exists()
    assert main(["validate", str(model)]) in (1, 2)
    captured = capsys.readouterr()
    assert says in captured.out + captured.err and "Traceback" not in captured.err


# 3. no verdict without a measurement ------------------------------------------------------------

def test_a_scan_without_a_usable_profile_gives_no_tolerance_verdict(scan, tmp_path, capsys):
    s = read_scan(scan)
    far = Scan(s.poses, s.points + np.array([0.0, 400.0]), s.offsets, s.meta)  # everything 400 mm beyond
    p = tmp_path / "far.npz"
    write_scan(far, p)
    out = tmp_path / "out"
    assert main(["adapt", str(SPECIMEN), "--scan", str(p), "--out", str(out)]) == 1
    text = capsys.readouterr().out
    assert "not measured" in text and "tolerances met" not in text
    plan = json.loads((out / "plan.json").read_text())
    assert plan["profiles_usable"] == 0 and plan["quality"]["construction_tolerances_met"] is None
    assert not _programs(out)
    report = (out / "report.html").read_text()
    assert "not measured" in report and "REFUSED" in report


# 5, 6. no stale, no half-written folders --------------------------------------------------------

@pytest.mark.parametrize("failure", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_a_run_that_fails_while_writing_leaves_the_earlier_run_untouched(failure, scan, earlier_run, tmp_path,
                                                                            monkeypatch, capsys):
    import bimadapt.report

    out = _copy_run(earlier_run, tmp_path / "run")
    (out / "notes.txt").write_text("the user's own file")
    before = _snapshot(out)

    def fail(*a, **k):
        raise failure

    monkeypatch.setattr(bimadapt.report, "write_report", fail)
    code = main(["adapt", str(SPECIMEN), "--scan", str(scan), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == (130 if isinstance(failure, KeyboardInterrupt) else 3)
    _one_line_error(err)
    assert _snapshot(out) == before
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no staging folder or lock left


def test_a_new_run_replaces_the_whole_earlier_set_and_keeps_the_users_files(scan, earlier_run, tmp_path):
    out = _copy_run(earlier_run, tmp_path / "run")
    (out / "OLD_PROGRAM.src").write_text("stale")
    (out / "notes.txt").write_text("the user's own file")
    assert main(["adapt", str(SPECIMEN), "--scan", str(scan), "--out", str(out)]) == 0
    assert not (out / "OLD_PROGRAM.src").exists() and (out / "notes.txt").read_text() == "the user's own file"
    assert _programs(out) and (out / "plan.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_run_into_a_symlinked_folder_replaces_the_linked_set_and_keeps_the_link(scan, earlier_run, tmp_path):
    real = _copy_run(earlier_run, tmp_path / "real")
    (real / "OLD_PROGRAM.src").write_text("stale")
    link = tmp_path / "out"
    link.symlink_to(real, target_is_directory=True)
    assert main(["adapt", str(SPECIMEN), "--scan", str(scan), "--out", str(link)]) == 0
    assert link.is_symlink() and link.resolve() == real.resolve()
    assert not (real / "OLD_PROGRAM.src").exists() and _programs(real) and (real / "plan.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "real"]


def test_an_interrupted_replacement_is_recovered_by_the_next_run(tmp_path):
    from bimadapt.atomic import folder_lock, staged_folder

    out = tmp_path / "run"
    old = tmp_path / ".run.old-x"
    (old / "run").mkdir(parents=True)
    (old / "run" / "plan.json").write_text("{}")
    (tmp_path / ".run.stage-y").mkdir()
    with folder_lock(out), staged_folder(out) as stage:
        assert (out / "plan.json").is_file()  # the earlier run was put back
        (stage / "plan.json").write_text("new")
    assert (out / "plan.json").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


# 7. one writer per folder ------------------------------------------------------------------------

def test_a_second_writer_into_a_locked_folder_gets_exit_2(scan, tmp_path, capsys):
    from bimadapt.atomic import folder_lock

    out = tmp_path / "run"
    with folder_lock(out):
        assert main(["adapt", str(SPECIMEN), "--scan", str(scan), "--out", str(out)]) == 2
        assert "another bimadapt run" in _one_line_error(capsys.readouterr().err)
    assert not out.exists()


def test_a_second_process_cannot_write_while_the_first_holds_the_folder(scan, tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from bimadapt.atomic import folder_lock\n"
        f"with folder_lock({str(tmp_path / 'run')!r}):\n    print('locked', flush=True); time.sleep(60)")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        r = subprocess.run([sys.executable, "-m", "bimadapt.cli", "adapt", str(SPECIMEN), "--scan", str(scan),
                            "--out", str(tmp_path / "run")], capture_output=True, text=True)
        assert r.returncode == 2 and "another bimadapt run" in r.stderr
    finally:
        holder.kill()
        holder.wait()


# 8. inputs are never outputs -------------------------------------------------------------------

def test_simulating_onto_the_model_or_without_the_npz_extension_is_refused(tmp_path, capsys):
    model = tmp_path / "m.ifc"
    model.write_bytes(SPECIMEN.read_bytes())
    before = model.read_bytes()
    for out in (model, tmp_path / "scan.ifc", tmp_path / "scan"):
        assert main(["simulate", str(model), "--as-built", "straight", "-o", str(out)]) == 2
        assert "-o" in _one_line_error(capsys.readouterr().err)
    assert model.read_bytes() == before and sorted(tmp_path.iterdir()) == [model]


def test_showing_a_scan_onto_itself_or_not_as_png_is_refused(scan, tmp_path, capsys):
    s = tmp_path / "s.npz"
    s.write_bytes(scan.read_bytes())
    before = s.read_bytes()
    for out in (s, tmp_path / "x.npz", tmp_path / "x"):
        assert main(["scan", "show", str(s), "-o", str(out)]) == 2
        _one_line_error(capsys.readouterr().err)
    assert s.read_bytes() == before and sorted(tmp_path.iterdir()) == [s]


def test_the_host_protocol_does_not_simulate_onto_an_input(tmp_path):
    from bimadapt import hostapi as H

    model = tmp_path / "m.ifc"
    model.write_bytes(SPECIMEN.read_bytes())
    before = model.read_bytes()
    for out in (model, tmp_path / "x.png"):
        resp = H.run({"protocol": H.PROTOCOL, "version": H.VERSION, "op": "simulate", "model": str(model),
                      "out": str(out), "as_built": "straight"})
        assert not resp["ok"] and resp["exit_code"] == 2 and "out" in resp["error"]
    assert model.read_bytes() == before and sorted(tmp_path.iterdir()) == [model]


def test_adapt_refuses_an_output_folder_where_an_input_would_be_replaced(scan, tmp_path, capsys):
    model = tmp_path / "plan.json.result.ifc"
    model.write_bytes(SPECIMEN.read_bytes())
    assert main(["adapt", str(model), "--scan", str(scan), "--out", str(tmp_path)]) == 2
    assert "would replace the input" in _one_line_error(capsys.readouterr().err)
    assert model.read_bytes() == SPECIMEN.read_bytes()


# 14. exit codes ----------------------------------------------------------------------------------

@pytest.mark.parametrize("argv, option", [
    (["simulate", "M", "--as-built", "straight", "--step", "0", "-o", "s.npz"], "--step"),
    (["simulate", "M", "--as-built", "straight", "--step", "nan", "-o", "s.npz"], "--step"),
    (["simulate", "M", "--as-built", "straight", "--seed", "-1", "-o", "s.npz"], "--seed"),
    (["simulate", "M", "--as-built", "straight", "--condition", "bogus", "-o", "s.npz"], "--condition"),
    (["localize", "calibrate-camera", "img.png", "--board", "9", "-o", "c.json"], "--board"),
    (["adapt", "M", "--scan", "S", "--out", "O", "--robot-sigma=-5,-1"], "--robot-sigma"),
    (["adapt", "M", "--scan", "S", "--out", "O", "--robot-pose=nan,0,0,0,0,0"], "--robot-pose"),
    (["adapt", "M", "--scan", "S", "--out", "O", "--robot-pose=1e300,0,0,0,0,0"], "--robot-pose"),
])
def test_a_bad_option_gets_one_line_naming_it_and_exit_2(argv, option, scan, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = [str(SPECIMEN) if a == "M" else str(scan) if a == "S" else a for a in argv]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    assert code == 2
    assert option in _one_line_error(capsys.readouterr().err)
    assert sorted(tmp_path.iterdir()) == []


def test_a_scan_with_no_profile_gets_exit_2(tmp_path, capsys):
    p = tmp_path / "empty.npz"
    np.savez(p, poses=np.zeros((0, 4, 4)), points=np.zeros((0, 2)), offsets=np.zeros(1, dtype=np.int64),
             meta=json.dumps({"format": "bimadapt-scan", "version": 1, "units": "mm", "sensor": {"name": "gocator2350"}}))
    assert main(["adapt", str(SPECIMEN), "--scan", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "empty.npz" in _one_line_error(capsys.readouterr().err)
    assert main(["scan", "show", str(p), "-o", str(tmp_path / "x.png")]) == 2
    assert not (tmp_path / "o").exists() and not (tmp_path / "x.png").exists()


def test_an_internal_error_gets_one_line_and_exit_3(monkeypatch, capsys):
    import bimadapt

    def boom(path):
        raise RuntimeError("a bug\nover two lines")

    monkeypatch.setattr(bimadapt, "load_model", boom)
    assert main(["joints", str(SPECIMEN)]) == 3
    assert "internal error: RuntimeError: a bug over two lines" in _one_line_error(capsys.readouterr().err)


def test_validate_into_a_closed_pipe_prints_no_traceback():
    cmd = [sys.executable, "-m", "bimadapt.cli", "validate"] + [str(SPECIMEN_USD)] * 40
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.readline()
    p.stdout.close()  # what `| head -1` does
    err = p.stderr.read().decode()
    p.wait()
    assert "Traceback" not in err and "BrokenPipe" not in err and p.returncode in (0, 141)


# 15. messages ----------------------------------------------------------------------------------

def test_a_folder_passed_as_a_model_is_called_a_folder(tmp_path, capsys):
    assert main(["joints", str(tmp_path)]) == 2
    assert "is a folder" in _one_line_error(capsys.readouterr().err)


def test_an_ifc_syntax_error_names_its_line(tmp_path, capsys):
    lines = SPECIMEN.read_text().split("\n")
    k = next(i for i, ln in enumerate(lines) if ln.startswith("#") and "(" in ln and i > 30)
    lines[k] = lines[k].replace("(", "(@@'", 1)
    p = tmp_path / "bad.ifc"
    p.write_text("\n".join(lines))
    assert main(["joints", str(p)]) == 2
    assert f"line {k + 1}" in _one_line_error(capsys.readouterr().err)


def test_a_usd_parse_error_names_its_line_without_the_cpp_source(tmp_path, capsys):
    p = _usd_variant(tmp_path, "bad.usda", 'def Xform "World"', 'deff Xform "World"')
    assert main(["joints", str(p)]) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert "line 8" in line and ".cpp" not in line and "pxrInternal" not in line


def test_adapt_names_the_files_it_wrote(scan, earlier_run, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["adapt", str(SPECIMEN), "--scan", str(scan), "--out", str(out)]) == 0
    wrote = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("wrote")][0]
    names = wrote.split(": ", 1)[1].split(", ")
    assert "plan.json" in names and any(n.endswith(".src") for n in names)
    assert "krl" not in names and "model" not in names
