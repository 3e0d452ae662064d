"""Calibration interchange (oitrack.interchange, `oitrack rig import/export`,
`oitrack calibrate --format`): OpenCV FileStorage YAML read and written by
OpenCV itself (cv2), Kalibr camchain/imu and ROS camera_info files in those
tools' documented layouts, and round trips OpenCV ↔ rig ↔ Kalibr exact to
1e-12."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from oitrack import _core, interchange
from oitrack.cli import main
from oitrack.interchange import kalibr, opencv, ros
from test_calibrate import rotation  # the one Euler-angle helper of the tests

cv2 = pytest.importorskip("cv2", reason="opencv-python-headless (the test extra) reads and writes OpenCV's files")


# A stereo calibration with full-precision numbers (no value is "round").
K1 = np.array([[532.8099218912345, 0.0, 342.49521860001], [0.0, 532.9334642213, 233.88792920007], [0.0, 0.0, 1.0]])
D1 = np.array([-0.28132557612345, 0.029113040612, 0.0012123433001, -0.000140825372, 0.0])
K2 = np.array([[535.91573396163199, 0.0, 342.28315473308373], [0.0, 535.1234567891, 235.57082909788173],
               [0.0, 0.0, 1.0]])
D2 = np.array([-0.26637260909660682, -0.038588898922304653, 0.0017831947042852964, -0.00028122100441115472, 0.0])
R12 = rotation(0.0123456789, -0.0456789123, 0.00789123456)
T12 = np.array([-0.0832156789012, 0.00123456789, -0.00456789012])


def cv2_write_stereo(path: Path) -> None:
    """The stereo file as OpenCV writes it: cv::FileStorage, stereo_calib.cpp's keys."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    for name, m in (("M1", K1), ("D1", D1.reshape(1, -1)), ("M2", K2), ("D2", D2.reshape(1, -1)), ("R", R12),
                    ("T", T12.reshape(3, 1))):
        fs.write(name, m)
    fs.release()


def cv2_read(path: Path, *names: str) -> dict[str, np.ndarray]:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        assert fs.isOpened(), path
        return {n: fs.getNode(n).mat() for n in names}
    finally:
        fs.release()


def rig_numbers(rig: dict) -> np.ndarray:
    """Every number of the cameras and stereo poses, distortion padded to 5 terms (the same model)."""
    out: list[float] = []
    for c in rig["cameras"]:
        out += [c["width"], c["height"], *np.ravel(c["K"]), *(list(c["dist"]) + [0.0] * (5 - len(c["dist"])))]
    st = rig["stereo"] if isinstance(rig["stereo"], list) else [rig["stereo"]]
    for e in st:
        out += [*np.ravel(e["R"]), *e["T"]]
    return np.array(out)


def run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main(args)
    out, err = capsys.readouterr()
    return rc, out, err


# --- OpenCV ------------------------------------------------------------------------


def test_reads_opencvs_own_sample_calibration(data_dir: Path) -> None:
    # left_intrinsics.yml was written by OpenCV's calibration sample (%YAML:1.0, mono layout).
    path = data_dir / "opencv-stereo" / "left_intrinsics.yml"
    cal = opencv.read(path)
    ref = cv2_read(path, "camera_matrix", "distortion_coefficients")
    (cam,) = cal.cameras
    assert (cam.width, cam.height) == (640, 480)
    assert np.array_equal(cam.K, ref["camera_matrix"])
    assert np.array_equal(cam.dist, ref["distortion_coefficients"].ravel())
    assert cam.dist.size == 5 and cam.fx == cam.fy  # the file's fixed aspect ratio


def test_reads_a_stereo_file_written_by_cv2(tmp_path: Path) -> None:
    path = tmp_path / "stereo.yml"
    cv2_write_stereo(path)
    assert path.read_text().startswith("%YAML")
    cal = opencv.read(path)
    assert [(c.width, c.height) for c in cal.cameras] == [(640, 480), (640, 480)]
    assert np.array_equal(cal.cameras[0].K, K1) and np.array_equal(cal.cameras[1].K, K2)
    assert np.array_equal(cal.cameras[0].dist, D1) and np.array_equal(cal.cameras[1].dist, D2)
    # stereoCalibrate's R, T (camera 1 → camera 2) are the rig's stereo (camera 0 → camera 1) unchanged.
    (e,) = cal.extrinsics
    assert np.array_equal(e.R, R12) and np.array_equal(e.T, T12)


def test_cv2_reads_the_opencv_file_oitrack_writes(tmp_path: Path) -> None:
    cal = interchange.Calibration((interchange.CameraModel("a", 640, 480, K1, D1),
                                   interchange.CameraModel("b", 800, 600, K2, D2[:4])),
                                  (interchange.Extrinsic(R12, T12),))
    path = tmp_path / "out.yml"
    interchange.write("opencv", cal, path)
    text = path.read_text()
    assert text.startswith("%YAML:1.0\n---\n") and "M1: !!opencv-matrix" in text
    got = cv2_read(path, "M1", "D1", "M2", "D2", "R", "T")
    assert np.array_equal(got["M1"], K1) and np.array_equal(got["M2"], K2)
    assert np.array_equal(got["D1"].ravel(), D1) and np.array_equal(got["D2"].ravel(), D2[:4])
    assert np.array_equal(got["R"], R12) and np.array_equal(got["T"].ravel(), T12)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.getNode("image_width").real() == 640 and fs.getNode("image_width2").real() == 800
    fs.release()
    back = opencv.read(path)
    assert (back.cameras[1].width, back.cameras[1].height) == (800, 600)


# --- round trips ---------------------------------------------------------------------


def test_round_trip_opencv_rig_kalibr_is_exact(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "stereo.yml"
    cv2_write_stereo(src)
    rig1 = tmp_path / "rig1.json"
    rc, out, err = run(["rig", "import", str(src), "--format", "opencv", "--out", str(rig1)], capsys)
    assert rc == 0, err
    assert "defaults for markers, imu, camera" in out
    r1 = json.loads(rig1.read_text())
    _core.rig_validate(json.dumps(r1))
    assert r1["calibration"]["defaults"] == ["markers", "imu", "camera"]
    # OpenCV → rig: exactly the numbers cv2 wrote.
    want = np.concatenate([[640, 480], K1.ravel(), D1, [640, 480], K2.ravel(), D2, R12.ravel(), T12])
    assert np.array_equal(rig_numbers(r1), want)

    camchain = tmp_path / "camchain.yaml"
    assert run(["rig", "export", str(rig1), "--format", "kalibr", "--out", str(camchain)], capsys)[0] == 0
    rig2 = tmp_path / "rig2.json"
    assert run(["rig", "import", str(camchain), "--format", "kalibr", "--out", str(rig2)], capsys)[0] == 0
    r2 = json.loads(rig2.read_text())
    assert np.abs(rig_numbers(r2) - rig_numbers(r1)).max() <= 1e-12
    assert [c["name"] for c in r2["cameras"]] == [c["name"] for c in r1["cameras"]]  # via rostopic

    back = tmp_path / "back.yml"
    assert run(["rig", "export", str(rig2), "--format", "opencv", "--out", str(back)], capsys)[0] == 0
    got = cv2_read(back, "M1", "D1", "M2", "D2", "R", "T")
    for name, ref in (("M1", K1), ("D1", D1), ("M2", K2), ("D2", D2), ("R", R12), ("T", T12)):
        g = got[name].ravel()
        if name.startswith("D"):  # radtan keeps k1 k2 p1 p2; k3 = 0 is the same model
            assert g.size == 4
            g = np.pad(g, (0, 1))
        assert np.abs(g - ref.ravel()).max() <= 1e-12, name


def test_three_camera_chain_composes_kalibr_links(tmp_path: Path) -> None:
    # Rig: each camera's pose from camera 0. Kalibr: each camera from the one before.
    r2, t2 = rotation(0.2, -0.1, 0.05), np.array([-0.31, 0.02, 0.01])
    cams = tuple(interchange.CameraModel(f"c{i}", 640, 480, K1, D1[:4]) for i in range(3))
    cal = interchange.Calibration(cams, (interchange.Extrinsic(R12, T12), interchange.Extrinsic(r2, t2)))
    doc = interchange._yaml.load(kalibr.camchain_dumps(cal), "camchain")
    link = np.array(doc["cam2"]["T_cn_cnm1"])
    x0 = np.array([0.1, -0.2, 1.5])
    x1 = R12 @ x0 + T12
    assert np.abs(link[:3, :3] @ x1 + link[:3, 3] - (r2 @ x0 + t2)).max() < 1e-14  # cam1 → cam2
    assert np.array_equal(np.array(doc["cam1"]["T_cn_cnm1"])[:3, 3], T12)
    back = kalibr.camchain_loads(kalibr.camchain_dumps(cal))
    for a, b in zip(back.extrinsics, cal.extrinsics):
        assert np.abs(a.R - b.R).max() <= 1e-12 and np.abs(a.T - b.T).max() <= 1e-12
    rig = interchange.to_rig(back)
    assert len(rig["stereo"]) == 2
    _core.rig_validate(json.dumps(rig))
    # OpenCV: R, T for camera 2 and R_13, T_13 for camera 3.
    again = opencv.loads(opencv.dumps(cal))
    assert np.array_equal(again.extrinsics[1].R, r2) and np.array_equal(again.extrinsics[1].T, t2)


# --- Kalibr's files --------------------------------------------------------------------

# Kalibr's camchain-imucam.yaml layout (its wiki's "YAML formats"): cam1 is 11 cm to the
# right of cam0 (+x), so T_cn_cnm1, which maps cam0's points into cam1, has t ≈ [-0.11, 0, 0].
KALIBR_CAMCHAIN = """\
cam0:
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
  distortion_model: radtan
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
  T_cam_imu:
  - [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975]
  - [0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768]
  - [-0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949]
  - [0.0, 0.0, 0.0, 1.0]
  timeshift_cam_imu: 0.0
cam1:
  T_cn_cnm1:
  - [0.999997256477881, 0.002312067192424, 0.000376008102415, -0.110073808127187]
  - [-0.002317135723281, 0.999898048506644, 0.014089835846648, 0.000399121547014]
  - [-0.000343393120525, -0.014090668452714, 0.999900662637729, -0.000853702503357]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [-0.28368365, 0.07451284, -0.00010473, -3.55590700e-05]
  distortion_model: radtan
  intrinsics: [457.587, 456.134, 379.999, 255.238]
  resolution: [752, 480]
  rostopic: /cam1/image_raw
"""

# Kalibr's imu.yaml (its input noise model), flat; its results nest the same keys under imu0.
KALIBR_IMU = """\
#Accelerometers
accelerometer_noise_density: 2.0000e-3   #Noise density (continuous-time)
accelerometer_random_walk:   3.0000e-3   #Bias random walk

#Gyroscopes
gyroscope_noise_density:     1.6968e-04   #Noise density (continuous-time)
gyroscope_random_walk:       1.9393e-05   #Bias random walk

rostopic:                    /imu0      #the IMU ROS topic
update_rate:                 200.0      #Hz (for discretization of the values above)
"""


def test_reads_a_kalibr_camchain_with_its_conventions(tmp_path: Path) -> None:
    path = tmp_path / "camchain-imucam.yaml"
    path.write_text(KALIBR_CAMCHAIN)
    cal = kalibr.read_camchain(path)
    c0, c1 = cal.cameras
    assert (c0.width, c0.height, c0.fx, c0.fy, c0.cx, c0.cy) == (752, 480, 458.654, 457.296, 367.215, 248.375)
    assert c0.dist.tolist() == [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]  # radtan = k1 k2 p1 p2
    assert (c0.name, c1.name) == ("cam0", "cam1")
    (e,) = cal.extrinsics
    assert e.T.tolist() == [-0.110073808127187, 0.000399121547014, -0.000853702503357]
    # Camera 1's centre in camera 0's frame: 11 cm along +x (to the right).
    centre = -e.R.T @ e.T
    assert centre[0] == pytest.approx(0.11007, abs=1e-4) and abs(centre[1]) < 1e-3 and abs(centre[2]) < 2e-3
    rig = interchange.to_rig(cal)
    _core.rig_validate(json.dumps(rig))
    assert rig["stereo"]["T"] == e.T.tolist()


def test_kalibr_imu_noise_maps_one_to_one(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    imu = tmp_path / "imu.yaml"
    imu.write_text(KALIBR_IMU)
    noise = kalibr.read_imu(imu)
    assert (noise.accel_noise, noise.accel_bias_walk, noise.gyro_noise, noise.gyro_bias_walk, noise.rate_hz) == (
        2.0e-3, 3.0e-3, 1.6968e-04, 1.9393e-05, 200.0)
    nested = tmp_path / "imu-results.yaml"
    nested.write_text("imu0:\n" + "".join(f"  {line}\n" for line in KALIBR_IMU.splitlines()
                                           if line and not line.startswith("#")) + "  time_offset: 0.0\n")
    assert kalibr.read_imu(nested) == noise
    # Into a camchain import: the rig keeps its scales, takes the densities and the rate.
    cams = tmp_path / "camchain.yaml"
    cams.write_text(KALIBR_CAMCHAIN)
    rig = tmp_path / "rig.json"
    rc, _, err = run(["rig", "import", str(cams), "--format", "kalibr", "--imu", str(imu), "--out", str(rig)], capsys)
    assert rc == 0, err
    r = json.loads(rig.read_text())
    assert r["imu"]["gyro_noise"] == 1.6968e-04 and r["imu"]["accel_bias_walk"] == 3.0e-3
    assert r["imu"]["rate_hz"] == 200.0 and r["imu"]["gyro_scale"] == interchange.rig_defaults()["imu"]["gyro_scale"]
    assert r["calibration"]["defaults"] == ["markers", "camera", "imu.gyro_scale", "imu.accel_scale"]
    # Back out: the same numbers; then kalibr-imu into an existing rig changes only imu.
    out = tmp_path / "imu-out.yaml"
    assert run(["rig", "export", str(rig), "--format", "kalibr-imu", "--out", str(out)], capsys)[0] == 0
    assert kalibr.read_imu(out) == noise
    before = json.loads(rig.read_text())
    other = tmp_path / "other-imu.yaml"
    other.write_text(KALIBR_IMU.replace("200.0", "250.0").replace("1.6968e-04", "8.7e-4"))
    assert run(["rig", "import", str(other), "--format", "kalibr-imu", "--out", str(rig)], capsys)[0] == 0
    after = json.loads(rig.read_text())
    assert after["imu"]["gyro_noise"] == 8.7e-4 and after["imu"]["rate_hz"] == 250.0
    assert after["cameras"] == before["cameras"] and after["stereo"] == before["stereo"]


def test_kalibr_refuses_what_radtan_cannot_hold(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cal = interchange.Calibration((interchange.CameraModel("a", 640, 480, K1, [-0.2, 0.05, 0.0, 0.0, 0.01]),
                                   interchange.CameraModel("b", 640, 480, K2, D2)), (interchange.Extrinsic(R12, T12),))
    with pytest.raises(ValueError, match=r"k3 = 0.01: Kalibr's radtan model has only k1 k2 p1 p2"):
        kalibr.camchain_dumps(cal)
    fisheye = tmp_path / "fisheye.yaml"
    fisheye.write_text(KALIBR_CAMCHAIN.replace("distortion_model: radtan", "distortion_model: equidistant", 1))
    rc, _, err = run(["rig", "import", str(fisheye), "--format", "kalibr", "--out", str(tmp_path / "r.json")], capsys)
    assert rc == 2 and len(err.splitlines()) == 1
    assert "cam0: distortion_model 'equidistant' is not supported" in err
    assert not (tmp_path / "r.json").exists()


# --- ROS camera_info ---------------------------------------------------------------------

# camera_calibration_parsers' YAML, as the ROS camera calibrator saves it (ost.yaml).
ROS_CAMERA_INFO = """\
image_width: 1024
image_height: 768
camera_name: narrow_stereo/left
camera_matrix:
  rows: 3
  cols: 3
  data: [1310.417259, 0.000000, 505.281633, 0.000000, 1312.093811, 390.627714, 0.000000, 0.000000, 1.000000]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.031877, 0.011437, 0.000412, -0.000271, 0.000000]
rectification_matrix:
  rows: 3
  cols: 3
  data: [0.999, 0.0, 0.0447, 0.0, 1.0, 0.0, -0.0447, 0.0, 0.999]
projection_matrix:
  rows: 3
  cols: 4
  data: [1300.0, 0.0, 500.0, 0.0, 0.0, 1300.0, 390.0, 0.0, 0.0, 0.0, 1.0, 0.0]
"""


def test_ros_camera_info_replaces_one_rig_camera(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "stereo.yml"
    cv2_write_stereo(src)
    rig = tmp_path / "rig.json"
    assert run(["rig", "import", str(src), "--format", "opencv", "--out", str(rig)], capsys)[0] == 0
    before = json.loads(rig.read_text())
    info = tmp_path / "left.yaml"
    info.write_text(ROS_CAMERA_INFO)
    rc, _, err = run(["rig", "import", str(info), "--format", "ros", "--camera", "1", "--out", str(rig)], capsys)
    assert rc == 0, err
    r = json.loads(rig.read_text())
    cam = r["cameras"][1]
    assert (cam["width"], cam["height"], cam["name"]) == (1024, 768, "narrow_stereo/left")
    assert cam["K"] == [[1310.417259, 0.0, 505.281633], [0.0, 1312.093811, 390.627714], [0.0, 0.0, 1.0]]
    assert cam["dist"] == [-0.031877, 0.011437, 0.000412, -0.000271, 0.0]
    assert r["cameras"][0] == before["cameras"][0] and r["stereo"] == before["stereo"]  # R, P not a pose
    # Rig → ROS → rig: exact; the written file is R = I, P = [K | 0].
    out = tmp_path / "cam1.yaml"
    assert run(["rig", "export", str(rig), "--format", "ros", "--camera", "1", "--out", str(out)], capsys)[0] == 0
    doc = interchange._yaml.load(out.read_text(), "x")
    assert doc["rectification_matrix"]["data"] == np.eye(3).ravel().tolist()
    assert doc["projection_matrix"]["data"][3] == 0.0 and doc["distortion_model"] == "plumb_bob"
    (back,) = ros.read(out).cameras
    assert np.array_equal(back.K, np.array(cam["K"])) and back.dist.tolist() == cam["dist"]
    # rational_polynomial for 8 terms; fisheye refused.
    eight = interchange.Calibration((interchange.CameraModel("w", 640, 480, K1, np.arange(1, 9) * 1e-3),))
    text = ros.dumps(eight)
    assert "rational_polynomial" in text and np.array_equal(ros.loads(text).cameras[0].dist, np.arange(1, 9) * 1e-3)
    with pytest.raises(ValueError, match="distortion_model 'equidistant' is not supported"):
        ros.loads(ROS_CAMERA_INFO.replace("plumb_bob", "equidistant"))


# --- oitrack calibrate --format -------------------------------------------------------------


def test_calibrate_points_stereo_writes_opencv_and_kalibr(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from test_calibrate import LEDS, synthesise, truth_rig, write_target

    truth = truth_rig((1334.0, 1334.0, 511.5, 383.5), [-0.04, 0.0, 0.0, 0.0, 0.0],
                      (1310.0, 1312.0, 505.0, 390.0), [-0.03, 0.01, 0.0, 0.0, 0.0], rotation(0.01, 0.12, -0.02),
                      [-0.25, 0.01, 0.03])
    csv = tmp_path / "views.csv"
    csv.write_text("view,camera,point,x,y\n" + "\n".join(synthesise(truth, 16, (0, 1), seed=4)) + "\n")
    target = str(write_target(tmp_path / "t.csv", LEDS))
    common = ["calibrate", "points", "--stereo", "--csv", str(csv), "--target", target, "--names", "right,left"]
    rig = tmp_path / "rig.json"
    assert run([*common, "--out", str(rig)], capsys)[0] == 0
    yml, chain = tmp_path / "stereo.yml", tmp_path / "camchain.yaml"
    assert run([*common, "--out", str(yml), "--format", "opencv"], capsys)[0] == 0
    assert run([*common, "--out", str(chain), "--format", "kalibr"], capsys)[0] == 0
    r = json.loads(rig.read_text())
    got = cv2_read(yml, "M1", "D1", "M2", "D2", "R", "T")
    assert np.array_equal(got["M1"], np.array(r["cameras"][0]["K"]))
    assert np.array_equal(got["D2"].ravel(), np.array(r["cameras"][1]["dist"]))
    assert np.array_equal(got["R"], np.array(r["stereo"]["R"])) and np.array_equal(got["T"].ravel(), r["stereo"]["T"])
    fs = cv2.FileStorage(str(yml), cv2.FILE_STORAGE_READ)
    assert fs.getNode("rms").real() == r["calibration"]["rms"]
    fs.release()
    from_chain = interchange.to_rig(kalibr.read_camchain(chain))
    assert np.abs(rig_numbers(from_chain) - rig_numbers(r)).max() <= 1e-12
    rc, _, err = run([*common, "--out", str(tmp_path / "x.yaml"), "--format", "ros"], capsys)
    assert rc == 2 and "a ROS camera_info holds one camera" in err and len(err.splitlines()) == 1


# --- bad input: one line, exit status 2 ------------------------------------------------------


MONO = ("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n"
        "   rows: 3\n   cols: 3\n   dt: d\n   data: [ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]\n"
        "distortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n"
        "   data: [ 0., 0., 0., 0., 0. ]\n")


def cv2_stereo_text(tmp: Path, **changes: np.ndarray) -> str:
    fs = cv2.FileStorage(str(tmp / "w.yml"), cv2.FILE_STORAGE_WRITE)
    items = {"M1": K1, "D1": D1.reshape(1, -1), "M2": K2, "D2": D2.reshape(1, -1), "R": R12, "T": T12.reshape(3, 1)}
    items.update(changes)
    for name, m in items.items():
        fs.write(name, m)
    fs.release()
    return (tmp / "w.yml").read_text()


BAD = {
    "not yaml": (lambda tmp: "key: [unclosed", "not valid YAML"),
    "no cameras": (lambda tmp: "%YAML:1.0\n---\nfoo: 1\n", "neither a stereo calibration"),
    "bad matrix": (lambda tmp: MONO.replace("rows: 3", "rows: 2"), "2x3 needs 6 numbers, data has 9"),
    "no size": (lambda tmp: cv2_stereo_text(tmp), "no image size (image_width, image_height): give it as --size"),
    "mono needs camera": (lambda tmp: MONO, "holds one camera: name the rig camera it replaces with --camera"),
    "not a rotation": (lambda tmp: "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n"
                       + cv2_stereo_text(tmp, R=2.0 * R12).split("---\n", 1)[1], "stereo.R"),
    "too many dist": (lambda tmp: "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n"
                      + cv2_stereo_text(tmp, D1=np.zeros((1, 6))).split("---\n", 1)[1],
                      "camera 1: 6 distortion coefficients"),
    "missing file": (None, "no such OpenCV YAML file"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_files_get_one_line_and_status_2(case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    make, want = BAD[case]
    f = tmp_path / "in.yml"
    if make is not None:
        f.write_text(make(tmp_path))
    out = tmp_path / "rig.json"
    rc, _, err = run(["rig", "import", str(f), "--format", "opencv", "--out", str(out)], capsys)
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("oitrack rig: error: "), err
    assert want in err, err
    assert not out.exists()  # nothing written


def test_import_into_an_existing_rig_checks_the_camera(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = tmp_path / "good.yml"
    cv2_write_stereo(good)
    rig = tmp_path / "rig.json"
    assert run(["rig", "import", str(good), "--format", "opencv", "--out", str(rig)], capsys)[0] == 0
    before = rig.read_text()
    info = tmp_path / "cam.yaml"
    info.write_text(ROS_CAMERA_INFO)
    for extra, want in ((["--camera", "5"], "--camera 5: the rig has cameras 0..1"),
                        ([], "holds one camera: name the rig camera it replaces with --camera INDEX")):
        rc, _, err = run(["rig", "import", str(info), "--format", "ros", "--out", str(rig), *extra], capsys)
        assert rc == 2 and len(err.splitlines()) == 1 and want in err, err
        assert rig.read_text() == before
    rc, _, err = run(["rig", "export", str(tmp_path / "none.json"), "--format", "kalibr", "--out", "x"], capsys)
    assert rc == 2 and "no such rig file" in err
    rc, _, err = run(["rig", "export", str(rig), "--format", "ros", "--out", str(tmp_path / "x.yaml")], capsys)
    assert rc == 2 and "a ROS camera_info holds one camera: choose it with --camera INDEX" in err


def test_calibrate_points_mono_writes_opencv_and_ros(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from test_calibrate import LEDS, synthesise, truth_rig, write_target

    truth = truth_rig((1334.0, 1329.0, 515.3, 380.7), [-0.06, 0.03, 0.0, 0.0, 0.0], (1334.0, 1329.0, 515.3, 380.7),
                      [], np.eye(3), [-0.2, 0.0, 0.0])
    csv = tmp_path / "views.csv"
    csv.write_text("view,camera,point,x,y\n" + "\n".join(synthesise(truth, 12, (0,), seed=5)) + "\n")
    common = ["calibrate", "points", "--csv", str(csv), "--target", str(write_target(tmp_path / "t.csv", LEDS)),
              "--name", "wii"]
    assert run([*common, "--out", str(tmp_path / "cam.json")], capsys)[0] == 0
    cam = json.loads((tmp_path / "cam.json").read_text())["camera"]
    assert run([*common, "--out", str(tmp_path / "cam.yml"), "--format", "opencv"], capsys)[0] == 0
    got = cv2_read(tmp_path / "cam.yml", "camera_matrix", "distortion_coefficients")
    assert np.array_equal(got["camera_matrix"], np.array(cam["K"]))
    assert np.array_equal(got["distortion_coefficients"].ravel(), np.array(cam["dist"]))
    assert run([*common, "--out", str(tmp_path / "cam.yaml"), "--format", "ros"], capsys)[0] == 0
    (info,) = ros.read(tmp_path / "cam.yaml").cameras
    assert info.name == "wii" and np.array_equal(info.K, np.array(cam["K"]))


@pytest.mark.parametrize("module,extra,args", [
    ("yaml", "interchange", ["rig", "export", "RIG", "--format", "kalibr", "--out", "OUT"]),
    ("mcap_ros2.writer", "mcap", ["export", "--mcap", "OUT", "--rig", "RIG", "--input", "STREAM"]),
    ("rerun", "view", ["view", "--rig", "RIG", "--input", "STREAM", "--save", "OUT"]),
])
def test_a_missing_extra_is_one_line(module: str, extra: str, args: list[str], tmp_path: Path,
                                     monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    from oitrack.sim import ScenarioConfig, simulate

    paths = simulate(ScenarioConfig(kind="static", duration=1.0, seed=1)).write(tmp_path / "run")
    monkeypatch.setitem(sys.modules, module, None)  # import fails as if not installed
    subst = {"RIG": str(paths["rig"]), "STREAM": str(paths["stream"]), "OUT": str(tmp_path / "out")}
    rc, _, err = run([subst.get(a, a) for a in args], capsys)
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert f"pip install 'oitrack[{extra}]'" in err
    assert not (tmp_path / "out").exists()
