"""The calibration workflow through the command line: calibrate tcp and frame into one record,
then plan with it, so the program is in robot base coordinates with the calibrated torch."""
import json

import numpy as np

from RemanuWorkbench.cli import main
from RemanuWorkbench.engine import calibration, cloud
from RemanuWorkbench.engine.frames import Frame
from RemanuWorkbench.engine.sample import make_sample


def test_record_from_both_calibrations_drives_plan(tmp_path, capsys):
    case = make_sample(n_points=200_000, with_cell=True)
    cell = case.cell
    poses = tmp_path / "poses.csv"
    poses.write_text("x,y,z,a,b,c\n" + "\n".join(",".join(f"{v:.6f}" for v in p.to_kuka())
                                                 for p in cell.pivot_poses) + "\n")
    record = tmp_path / "cell.json"
    plane = ",".join(f"{v:.6f}" for v in cell.plane_pose.to_kuka())
    assert main(["calibrate", "tcp", str(poses), "--plane-pose", plane, "--record", str(record)]) == 0
    tool, base = calibration.read_calibration_record(record)
    assert base is None and tool.is_close(cell.true_tool, tol_mm=0.15, tol_deg=0.05)

    scan = tmp_path / "scan.ply"
    cloud.write_ply(scan, case.points)
    capsys.readouterr()
    assert main(["markers", str(scan), "--diameter", str(cell.ball_diameter_mm), "--json"]) == 0
    found = json.loads(capsys.readouterr().out)
    scanner = {m["id"]: np.array(m["centre"]) for m in found["markers"]}
    touched = np.array([(f @ tool).translation - [0, 0, cell.ball_diameter_mm / 2] for f in cell.ball_touch_poses])
    robot = calibration.match_markers(scanner, touched)
    s_csv, r_csv = tmp_path / "s.csv", tmp_path / "r.csv"
    for path, markers in ((s_csv, scanner), (r_csv, robot)):
        path.write_text("id,x,y,z\n" + "".join(f"{i},{p[0]:.5f},{p[1]:.5f},{p[2]:.5f}\n" for i, p in markers.items()))
    assert main(["calibrate", "frame", "--scanner", str(s_csv), "--robot", str(r_csv), "--record", str(record)]) == 0
    tool2, base = calibration.read_calibration_record(record)
    assert tool2.is_close(tool, 1e-6, 1e-6)          # the frame step kept the TCP in the record
    assert base.is_close(case.scanner_to_base, tol_mm=0.3, tol_deg=0.05)

    out = tmp_path / "job"
    status = main(["plan", str(scan), "--calibration", str(record), "--marker-diameter",
                   str(cell.ball_diameter_mm), "--out", str(out)])
    s = json.loads((out / "summary.json").read_text())
    assert s["robot"]["placement"].startswith("calibrated")
    assert Frame.from_dict(s["robot"]["base"]).is_close(base, 1e-3, 1e-3)
    assert status == 0 and len(s["defects"]) == 2
