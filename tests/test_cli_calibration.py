"""`bimadapt cell simulate-calibration | calibrate-sensor | plan-calibration`: the crew's round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bimadapt.cli import main
from bimadapt.model.cell import default_cell_path, load_cell
from bimadapt.sense.handeye import hand_eye_error
from bimadapt.sense.scanfile import read_truth

CELL = str(default_cell_path())


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    out = tmp_path_factory.mktemp("cal")
    assert main(["cell", "simulate-calibration", "--cell", CELL, "--artefact", "sphere:d=50", "--poses", "24",
                 "--seed", "4", "--hand-eye-error", "1.2,0.6", "-o", str(out)]) == 0
    return out


def test_simulate_then_calibrate_writes_a_new_cell_closer_to_the_truth(simulated, tmp_path, capsys):
    new = tmp_path / "calibrated.toml"
    before = (default_cell_path().read_bytes(), (simulated / "calibration.npz").read_bytes())
    assert main(["cell", "calibrate-sensor", "--cell", CELL, str(simulated / "calibration.npz"), "-o", str(new)]) == 0
    assert (default_cell_path().read_bytes(), (simulated / "calibration.npz").read_bytes()) == before
    cell = load_cell(new)
    truth = read_truth(simulated / "calibration.npz")
    T_true = np.array(truth["T_flange_sensor_true"])
    mm0, deg0 = hand_eye_error(np.array(truth["T_flange_sensor_believed"]), T_true)
    mm, deg = hand_eye_error(cell.sensor.T_flange_sensor, T_true)
    assert mm < 0.3 * mm0 and deg < 0.2 * deg0
    cal = cell.sensor.calibration
    assert cal.artefact == "sphere:d=50" and cal.poses == 24 and cal.condition_number < 100
    assert all(s > 0 for s in cal.sigma_mm + cal.sigma_deg)
    # the sensor arm's TOOL was the mount (poses recorded as T_base_sensor): it follows
    assert np.allclose(cell.robot("sensor_arm").tool.T, cell.sensor.T_flange_sensor)
    assert main(["cell", str(new)]) == 0
    assert "hand-eye calibrated" in capsys.readouterr().out


def test_calibrate_refuses_to_overwrite_its_input(simulated, tmp_path):
    copy = tmp_path / "cell.toml"
    copy.write_bytes(default_cell_path().read_bytes())
    assert main(["cell", "calibrate-sensor", "--cell", str(copy), str(simulated / "calibration.npz"),
                 "-o", str(copy)]) == 2
    assert copy.read_bytes() == default_cell_path().read_bytes()


def test_a_wrong_artefact_size_is_refused_and_no_cell_is_written(simulated, tmp_path, capsys):
    new = tmp_path / "bad.toml"
    assert main(["cell", "calibrate-sensor", "--cell", CELL, str(simulated / "calibration.npz"),
                 "--artefact", "sphere:d=51", "-o", str(new)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "diameter" in err[0]
    assert "[refused: wrong_size]" in err[0] or "[refused: residuals]" in err[0]  # the typed reason (Refusal)
    assert not new.exists()


def test_a_malformed_artefact_is_bad_input(simulated, tmp_path):
    assert main(["cell", "calibrate-sensor", "--cell", CELL, str(simulated / "calibration.npz"),
                 "--artefact", "cube:a=1", "-o", str(tmp_path / "x.toml")]) == 2


def test_plan_calibration_writes_a_csv_and_a_krl_program(tmp_path, capsys):
    out = tmp_path / "plan"
    assert main(["cell", "plan-calibration", "--cell", CELL, "--artefact", "sphere:d=50", "--at", "1500,0,300",
                 "-n", "20", "-o", str(out)]) == 0
    assert "condition number" in capsys.readouterr().out
    rows = (out / "calibration_poses.csv").read_text().splitlines()
    assert rows[0] == "pose,x_mm,y_mm,z_mm,a_deg,b_deg,c_deg" and len(rows) == 21
    src = (out / "HANDEYE_CAL.src").read_bytes()
    assert src.startswith(b"&ACCESS RVP\r\n&REL 1\r\nDEF HANDEYE_CAL( )\r\n")
    text = src.decode("ascii")
    assert b"\n" not in src.replace(b"\r\n", b"") and "BAS (#INITMOV,0 )" in text
    assert text.count("PTP XCAL") == 20 and text.count("WAIT SEC") == 20 and text.rstrip().endswith("END")
    dat = (out / "HANDEYE_CAL.dat").read_text()
    assert dat.count("DECL FRAME XCAL") == 20


def test_plan_calibration_refuses_a_sphere_out_of_reach(tmp_path):
    assert main(["cell", "plan-calibration", "--cell", CELL, "--at", "3200,0,300", "--plan", "spread",
                 "-o", str(tmp_path / "p")]) == 1
    assert not (tmp_path / "p").exists()
    # the optimal plan's candidates: too few of them within the arm's reach
    assert main(["cell", "plan-calibration", "--cell", CELL, "--at", "4000,0,300", "-o", str(tmp_path / "q")]) == 1
    assert not (tmp_path / "q").exists()


def test_the_cell_check_command_still_takes_a_file():
    assert main(["cell", CELL]) == 0


def test_register_bases_writes_the_dispenser_arms_registration(tmp_path):
    from bimadapt.frames import pose_from_xyzabc, transform_points

    T_a_b = pose_from_xyzabc(1210.0, 4.0, -2.0, 0.1, -0.05, 179.7)
    b = np.array([[900.0, -300, 50], [1500, 250, 80], [1100, 400, 300], [1300, -200, 250]])
    a = transform_points(T_a_b, b)
    csv = tmp_path / "centres.csv"
    csv.write_text("a_x_mm,a_y_mm,a_z_mm,b_x_mm,b_y_mm,b_z_mm\n"
                   + "".join(",".join(f"{v:.6f}" for v in (*pa, *pb)) + "\n" for pa, pb in zip(a, b)))
    new = tmp_path / "registered.toml"
    assert main(["cell", "register-bases", "--cell", CELL, "--centres", str(csv), "-o", str(new)]) == 0
    cell = load_cell(new)
    assert np.allclose(cell.T_base_base("sensor_arm", "dispenser_arm"), T_a_b, atol=1e-5)
    bad = tmp_path / "bad.csv"
    bad.write_text("a_x_mm,a_y_mm\n1,2\n")
    assert main(["cell", "register-bases", "--cell", CELL, "--centres", str(bad), "-o", str(tmp_path / "x.toml")]) == 2


def _scan_of(sim, path):
    from bimadapt.sense.scanfile import write_scan

    return str(write_scan(sim.scan, path))


@pytest.mark.parametrize("case, reason", [("few", "too_few_poses"), ("parallel", "ill_conditioned")])
def test_a_bad_calibration_set_is_refused_with_its_reason_end_to_end(tmp_path, capsys, case, reason):
    from bimadapt.frames import pose_from_xyzabc
    from bimadapt.sense.artefact import Sphere
    from bimadapt.sense.handeye_sim import simulate_calibration

    cell = load_cell(CELL)
    if case == "few":  # 5 poses: fewer than the 8 the calibration needs
        sim = simulate_calibration(cell, Sphere(50.0), (1500, 0, 300), n_poses=5, seed=2)
    else:  # 12 poses, one orientation, only shifted: the mount and the sphere's centre are inseparable
        down = pose_from_xyzabc(0, 0, 0, 180.0, 0, 0)[:3, :3]
        T = np.stack([np.eye(4)] * 12)
        T[:, :3, :3] = down @ cell.sensor.T_flange_sensor[:3, :3].T
        T[:, :3, 3] = (1500.0, 0.0, 300.0 + 500.0 + 125.0) + np.column_stack(
            [np.linspace(-6, 6, 12), np.linspace(-10, 10, 12)[::-1], np.linspace(-30, 30, 12)])
        sim = simulate_calibration(cell, Sphere(50.0), (1500, 0, 300), seed=2, T_base_flange=T)
        assert sum(len(sim.scan.profile(i)) >= 20 for i in range(12)) >= 8
    new = tmp_path / "new.toml"
    assert main(["cell", "calibrate-sensor", "--cell", CELL, _scan_of(sim, tmp_path / "cal.npz"),
                 "-o", str(new)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"[refused: {reason}]" in err[0]
    assert not new.exists()


def test_a_step_block_round_trip_from_the_command_line(tmp_path):
    sim_dir, new = tmp_path / "sim", tmp_path / "step.toml"
    assert main(["cell", "simulate-calibration", "--cell", CELL, "--artefact", "step:h=20", "--poses", "14",
                 "--seed", "3", "--hand-eye-error", "1.5,0.8", "--ideal", "-o", str(sim_dir)]) == 0
    assert main(["cell", "calibrate-sensor", "--cell", CELL, str(sim_dir / "calibration.npz"), "-o", str(new)]) == 0
    truth = read_truth(sim_dir / "calibration.npz")
    mm, deg = hand_eye_error(load_cell(new).sensor.T_flange_sensor, np.array(truth["T_flange_sensor_true"]))
    assert mm < 0.15 and deg < 0.05  # the realistic robot's repeatability is assumed by default
    assert load_cell(new).sensor.calibration.artefact == "step:h=20"
    # the wrong step height is refused, nothing written
    assert main(["cell", "calibrate-sensor", "--cell", CELL, str(sim_dir / "calibration.npz"), "--artefact",
                 "step:h=21", "-o", str(tmp_path / "bad.toml")]) == 1
    assert not (tmp_path / "bad.toml").exists()


def _touches(tcp, n, spread_deg, seed=0):
    """CSV rows of n flange poses whose TCP ``tcp`` touches one point."""
    from bimadapt.frames import pose_from_xyzabc, pose_to_xyzabc

    rng = np.random.default_rng(seed)
    point = np.array([1800.0, 200.0, 400.0])
    rows = ["pose,x_mm,y_mm,z_mm,a_deg,b_deg,c_deg"]
    for i in range(n):
        a, b, c = rng.uniform(-spread_deg, spread_deg, 3) + (0.0, 90.0, 0.0)
        R = pose_from_xyzabc(0, 0, 0, c, b, a)[:3, :3]
        t = point - R @ tcp
        x, y, z, rx, ry, rz = pose_to_xyzabc(pose_from_xyzabc(*t, c, b, a))
        rows.append(f"{i + 1},{x:.6f},{y:.6f},{z:.6f},{rz:.6f},{ry:.6f},{rx:.6f}")
    return "\n".join(rows) + "\n"


def test_calibrate_tcp_writes_the_tool_and_its_record_into_a_new_cell(tmp_path, capsys):
    tcp = np.array([301.5, -2.0, 1.2])
    csv = tmp_path / "touches.csv"
    csv.write_text(_touches(tcp, 6, 35.0))
    new = tmp_path / "tcp.toml"
    before = default_cell_path().read_bytes()
    assert main(["cell", "calibrate-tcp", "--cell", CELL, "--poses", str(csv), "-o", str(new)]) == 0
    assert default_cell_path().read_bytes() == before
    old, cell = load_cell(CELL), load_cell(new)
    r, r0 = cell.robot("dispenser_arm"), old.robot("dispenser_arm")
    t = r.tool.value if r.tool.is_number else r.tool.frame
    t0 = r0.tool.value if r0.tool.is_number else r0.tool.frame
    assert np.allclose([t.x, t.y, t.z], tcp, atol=1e-4) and (t.a, t.b, t.c) == (t0.a, t0.b, t0.c)
    assert r.tool_calibration.poses == 6 and r.tool_calibration.method.startswith("four-point")
    assert "TCP of dispenser_arm" in capsys.readouterr().out
    assert main(["cell", str(new)]) == 0
    # the input is never the output
    assert main(["cell", "calibrate-tcp", "--cell", str(new), "--poses", str(csv), "-o", str(new)]) == 2


@pytest.mark.parametrize("n, spread, code, token", [(3, 35.0, 1, "too_few_poses"), (6, 5.0, 1, "ill_conditioned")])
def test_calibrate_tcp_refuses_a_bad_touch_set(tmp_path, capsys, n, spread, code, token):
    csv = tmp_path / "touches.csv"
    csv.write_text(_touches(np.array([300.0, 0.0, 0.0]), n, spread))
    assert main(["cell", "calibrate-tcp", "--cell", CELL, "--poses", str(csv), "-o", str(tmp_path / "x.toml")]) == code
    assert f"[refused: {token}]" in capsys.readouterr().err
    assert not (tmp_path / "x.toml").exists()


def test_calibrate_tcp_names_a_bad_csv(tmp_path, capsys):
    csv = tmp_path / "touches.csv"
    csv.write_text("x_mm,y_mm,z_mm,a_deg,b_deg\n1,2,3,4,5\n")
    assert main(["cell", "calibrate-tcp", "--cell", CELL, "--poses", str(csv), "-o", str(tmp_path / "x.toml")]) == 2
    assert "touches.csv: missing column(s) c_deg" in capsys.readouterr().err
