"""MCAP export and recording (oitrack.mcapio, `oitrack export --mcap`, `oitrack
record --mcap`, `oitrack replay` of an .mcap): decoded message by message by
the mcap library's own ROS 2 reader, against the TUM poses and status of
`oitrack replay`, the raw stream byte for byte, and the rig attachment; and
read by rerun's MCAP loader (in process, and through `rerun mcap convert`)."""
from __future__ import annotations

import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

import oitrack
from oitrack import _core, mcapio
from oitrack.cli import main

mcap_reader = pytest.importorskip("mcap.reader", reason="the mcap extra")
ros2_decoder = pytest.importorskip("mcap_ros2.decoder", reason="the mcap extra")

CLI = [sys.executable, "-m", "oitrack.cli"]


@pytest.fixture(scope="module")
def exported(rail_scenario: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("mcap")
    paths = rail_scenario.write(d / "run")
    out = d / "run.mcap"
    assert main(["export", "--mcap", str(out), "--rig", str(paths["rig"]), "--input", str(paths["stream"])]) == 0
    tum, status = d / "ref.tum", d / "ref.status"
    assert main(["replay", "--rig", str(paths["rig"]), "--input", str(paths["stream"]), "--out", str(tum),
                 "--status", str(status), "--quiet"]) == 0
    return {**paths, "mcap": out, "tum": tum, "status": status}


@dataclass
class Decoded:
    topic: str
    schema: str
    ros_msg: Any
    log_time_ns: int
    sequence: int


def by_topic(path: Path) -> dict[str, list[Decoded]]:
    """Every message, decoded by the mcap library's ROS 2 decoder (mcap_ros2, from the schemas in the
    file), grouped by topic, in log-time order."""
    out: dict[str, list[Decoded]] = {}
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[ros2_decoder.DecoderFactory()])
        for schema, channel, message, msg in reader.iter_decoded_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append(Decoded(channel.topic, schema.name, msg, message.log_time,
                                                             message.sequence))
    return out


def test_read_ros2_messages_decodes_every_message(exported: dict[str, Path]) -> None:
    with warnings.catch_warnings():  # the module warns that it is deprecated (mcap-ros2-support 0.6)
        warnings.filterwarnings("ignore", message=r"the :py:mod:`mcap_ros1\.reader` module is deprecated",
                                category=DeprecationWarning)
        from mcap_ros2.reader import read_ros2_messages
    poses = [m.ros_msg for m in read_ros2_messages(str(exported["mcap"]), topics=["/oitrack/pose"])]
    ref = np.loadtxt(exported["tum"])
    got = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for m in poses])
    assert got.shape == ref[:, 1:4].shape and np.abs(got - ref[:, 1:4]).max() < 0.6e-9
    topics = {m.channel.topic for m in read_ros2_messages(str(exported["mcap"]))}
    assert topics == set(mcapio.TOPICS.values())


def stamp(s: Any) -> float:
    return s.sec + s.nanosec * 1e-9


def test_poses_equal_the_tum_poses(exported: dict[str, Path]) -> None:
    msgs = by_topic(exported["mcap"])
    assert set(msgs) == set(mcapio.TOPICS.values())
    poses = msgs["/oitrack/pose"]
    assert poses[0].schema == "geometry_msgs/msg/PoseWithCovarianceStamped"
    ref = np.loadtxt(exported["tum"])
    assert len(poses) == len(ref) > 1000
    got = np.array([[stamp(m.ros_msg.header.stamp), m.ros_msg.pose.pose.position.x, m.ros_msg.pose.pose.position.y,
                     m.ros_msg.pose.pose.position.z, m.ros_msg.pose.pose.orientation.x,
                     m.ros_msg.pose.pose.orientation.y, m.ros_msg.pose.pose.orientation.z,
                     m.ros_msg.pose.pose.orientation.w] for m in poses])
    assert np.abs(got[:, 0] - ref[:, 0]).max() < 0.6e-6  # TUM prints t to the microsecond
    assert np.abs(got[:, 1:] - ref[:, 1:]).max() < 0.6e-9  # and the pose to 1e-9
    assert all(m.log_time_ns == m.ros_msg.header.stamp.sec * 10**9 + m.ros_msg.header.stamp.nanosec for m in poses)
    assert {m.ros_msg.header.frame_id for m in poses} == {"camera0"}
    # The covariance: the filter's position and attitude variances on the diagonal.
    cov = np.array(poses[-1].ros_msg.pose.covariance).reshape(6, 6)
    assert np.all(np.diag(cov) > 0) and np.count_nonzero(cov - np.diag(np.diag(cov))) == 0
    assert np.diag(cov)[:3].max() < 1e-4  # position σ below a centimetre at the end of the rail run
    # riekf's attitude error is half the rotation vector: the rotation variance is 4 × its variance.
    traj = oitrack.replay(exported["rig"], exported["stream"])
    assert np.array_equal(np.diag(cov), np.concatenate([traj.cov_diag[-1, 0:3], 4.0 * traj.cov_diag[-1, 6:9]]))
    # Status: the words of `oitrack replay --status`, pose by pose.
    status = [line.split()[1] for line in exported["status"].read_text().splitlines()]
    got_status = [m.ros_msg.name for m in msgs["/oitrack/pose_status"]]
    assert got_status == status and "OK" in status
    assert all(m.ros_msg.status == {"OK": 0, "COASTING": 1, "INVALID": 2}[m.ros_msg.name]
               for m in msgs["/oitrack/pose_status"])


def test_raw_stream_imu_and_blobs(exported: dict[str, Path], rail_scenario: Any) -> None:
    msgs = by_topic(exported["mcap"])
    stream = exported["stream"].read_bytes()
    raw = msgs["/oitrack/raw"]
    assert b"".join(bytes(m.ros_msg.data) for m in raw) == stream  # in log-time order, byte for byte
    assert [m.sequence for m in raw] == list(range(len(raw)))
    dec = _core.decode(stream, len(rail_scenario.rig["cameras"]))
    imu = msgs["/oitrack/imu"]
    assert len(imu) == len(dec["imu_t"]) and imu[0].schema == "sensor_msgs/msg/Imu"
    i = len(imu) // 2
    gyro = np.array([imu[i].ros_msg.angular_velocity.x, imu[i].ros_msg.angular_velocity.y,
                     imu[i].ros_msg.angular_velocity.z])
    assert np.array_equal(gyro, dec["imu_gyro"][i] * rail_scenario.rig["imu"]["gyro_scale"])
    acc = imu[i].ros_msg.linear_acceleration
    assert 9.0 < np.linalg.norm([acc.x, acc.y, acc.z]) < 10.6  # specific force on the rail: about g
    assert imu[i].ros_msg.orientation_covariance[0] == -1.0
    assert abs(stamp(imu[i].ros_msg.header.stamp) - dec["imu_t"][i]) < 1e-9
    blobs = msgs["/oitrack/blobs"]
    assert len(blobs) == len(dec["camera_t"])
    b = dec["camera_blobs"][5]
    seen = np.isfinite(b[:, :, 0])
    m = blobs[5].ros_msg
    assert len(m.x) == int(seen.sum()) > 0
    assert np.array_equal(np.array(m.x), b[seen][:, 0]) and list(m.camera) == list(np.nonzero(seen)[0])


def test_rig_attachment_and_replay_reads_the_mcap(exported: dict[str, Path], tmp_path: Path) -> None:
    with open(exported["mcap"], "rb") as f:
        atts = list(mcap_reader.make_reader(f).iter_attachments())
    assert [(a.name, a.media_type) for a in atts] == [("rig.json", "application/json")]
    assert bytes(atts[0].data) == exported["rig"].read_bytes()
    # oitrack replay: the raw channel back, the rig from the attachment; the same TUM file.
    out = tmp_path / "again.tum"
    assert main(["replay", "--input", str(exported["mcap"]), "--out", str(out), "--quiet"]) == 0
    assert out.read_bytes() == exported["tum"].read_bytes()
    assert mcapio.read_raw(exported["mcap"]) == exported["stream"].read_bytes()


def test_damaged_stream_keeps_every_byte(rail_scenario: Any, tmp_path: Path) -> None:
    s = bytearray(rail_scenario.stream[:20000])
    s[1234] ^= 0xFF  # a flipped byte: a CRC failure
    damaged = b"\x00\xa5junk" + bytes(s[:9000]) + b"\xa5\x5a\x01" + bytes(s[9000:]) + b"\xa5\x5a\x02\x10tail"
    chunks = list(mcapio.split_raw(damaged))
    assert b"".join(damaged[c.start:c.end] for c in chunks) == damaged
    assert all(a.t_ns <= b.t_ns for a, b in zip(chunks, chunks[1:]))
    out = tmp_path / "raw.mcap"
    counts = mcapio.write_mcap(out, damaged)  # no rig: the raw channel only
    assert counts["raw"] == len(chunks) and counts["pose"] == 0
    assert mcapio.read_raw(out) == damaged
    assert list(by_topic(out)) == ["/oitrack/raw"] and len(by_topic(out)["/oitrack/raw"]) == len(chunks)


def test_bad_inputs_get_one_line(tmp_path: Path, exported: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    fake = tmp_path / "fake.mcap"
    fake.write_bytes(mcapio.MAGIC + b"not really")
    cases = [
        (["replay", "--input", str(fake), "--rig", str(exported["rig"])], "cannot read the MCAP file"),
        (["replay", "--input", str(exported["stream"]), "--out", str(tmp_path / "x.tum")], "--rig is required"),
        (["export", "--mcap", str(tmp_path / "no" / "x.mcap"), "--rig", str(exported["rig"]), "--input",
          str(exported["stream"])], "cannot write the MCAP file"),
        (["export", "--mcap", str(tmp_path / "y.mcap"), "--input", str(exported["stream"])], "--rig is required"),
    ]
    for args, want in cases:
        assert main(args) == 2, args
        err = capsys.readouterr().err
        assert len(err.splitlines()) == 1 and want in err, err


def test_record_mcap_from_the_emulator(tmp_path: Path) -> None:
    from oitrack import sim

    sc = sim.simulate(sim.ScenarioConfig(kind="rail", duration=3.0, seed=2))
    paths = sc.write(tmp_path / "emu")
    p = subprocess.Popen([*CLI, "emulate", "--stream", str(paths["stream"]), "--rig", str(paths["rig"]),
                          "--rate-scale", "2", "--start-delay", "0.3"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    port = p.stdout.readline().strip() if p.stdout else ""
    assert port.startswith("/dev/"), port
    out = tmp_path / "rec.mcap"
    r = subprocess.run([*CLI, "record", "--port", port, "--baud", "460800", "--out", str(out), "--mcap", "--rig",
                        str(paths["rig"]), "--duration", "20", "--quiet"], capture_output=True, text=True, timeout=60)
    p.communicate(timeout=30)
    assert r.returncode == 0, r.stderr
    assert not Path(str(out) + ".part").exists()
    assert mcapio.read_raw(out) == paths["stream"].read_bytes()
    msgs = by_topic(out)
    traj = oitrack.replay(paths["rig"], paths["stream"])
    assert len(msgs["/oitrack/pose"]) == len(traj) > 0
    assert mcapio.read_rig(out) == paths["rig"].read_text()


def rerun_cli() -> Path:
    """The rerun executable that rerun-sdk installs (the viewer and its CLI)."""
    import rerun_cli as pkg

    return Path(pkg.__file__).parent / "rerun"


@pytest.fixture(scope="module", params=["McapReader", "rerun mcap convert"])
def rerun_chunks(request: pytest.FixtureRequest, exported: dict[str, Path],
                 tmp_path_factory: pytest.TempPathFactory) -> list[Any]:
    """Our MCAP as rerun loads it: in process (rerun.chunk.McapReader), or converted to an .rrd by the
    rerun CLI (`rerun mcap convert`) and read back with rerun.chunk.RrdReader."""
    rr_chunk = pytest.importorskip("rerun.chunk", reason="the view extra (rerun-sdk)")
    if request.param == "McapReader":
        return list(rr_chunk.McapReader(exported["mcap"]).stream().to_chunks())
    rrd = tmp_path_factory.mktemp("rerun") / "run.rrd"
    r = subprocess.run([str(rerun_cli()), "mcap", "convert", str(exported["mcap"]), "-o", str(rrd)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    reader = rr_chunk.RrdReader(rrd)
    assert len(reader.recordings()) == 1
    return list(reader.stream().to_chunks())


def rerun_column(chunks: list[Any], entity: str, column: str, per_row: int = 1) -> tuple[NDArray[np.int64], Any]:
    """One component of an entity over its temporal rows, ``per_row`` instances in each, in log-time
    order (stable): (the ``message_log_time`` timeline in ns, one pyarrow array of the rows' lists)."""
    import pyarrow as pa

    times, values = [], []
    for c in chunks:
        if c.entity_path != entity or c.is_static:
            continue
        rb = c.to_record_batch()
        if column not in rb.schema.names:
            continue
        col = rb.column(column)
        assert col.null_count == 0 and set(col.value_lengths().to_pylist()) == {per_row}, (entity, column)
        times.append(rb.column("message_log_time").cast(pa.int64()).to_numpy())
        values.append(col)
    assert values, (entity, column)
    t = np.concatenate(times)
    order = np.argsort(t, kind="stable")
    rows = pa.concat_arrays(values).take(pa.array(order))
    return t[order], rows.flatten() if per_row == 1 else rows


def fields(struct: Any, *paths: str) -> NDArray[np.float64]:
    """Columns of nested struct fields ("pose.pose.position.x", ...) as an (n, len(paths)) array."""
    out = []
    for path in paths:
        a = struct
        for name in path.split("."):
            a = a.field(name)
        out.append(a.to_numpy(zero_copy_only=False))
    return np.column_stack(out)


def test_rerun_reads_the_mcap(rerun_chunks: list[Any], exported: dict[str, Path], rail_scenario: Any) -> None:
    """A reader other than the mcap library: rerun's MCAP loader (its ros2msg decoder for sensor_msgs/Imu,
    its ROS 2 schema reflection for the other four types) gets every message of every topic with the
    values we wrote, against mcap_ros2's decoding of the same file."""
    msgs = by_topic(exported["mcap"])
    rows: dict[str, int] = {}
    for c in rerun_chunks:
        if not c.is_static and c.entity_path.startswith("/oitrack/"):
            rows[c.entity_path] = rows.get(c.entity_path, 0) + c.num_rows
    assert rows == {t: len(v) for t, v in msgs.items()}
    assert set(rows) == set(mcapio.TOPICS.values())

    # Poses: geometry_msgs/msg/PoseWithCovarianceStamped has no semantic decoder in rerun 0.46
    # (PoseStamped has): reflected from the schema into a struct column, field for field.
    t, pose = rerun_column(rerun_chunks, "/oitrack/pose", "geometry_msgs.msg.PoseWithCovarianceStamped:message")
    ref = msgs["/oitrack/pose"]
    assert np.array_equal(t, [m.log_time_ns for m in ref])
    stamp_ns = fields(pose, "header.stamp.sec", "header.stamp.nanosec").astype(np.int64)
    assert np.array_equal(stamp_ns[:, 0] * 10**9 + stamp_ns[:, 1], t)
    axes = [f"pose.pose.{v}.{a}" for v, ax in (("position", "xyz"), ("orientation", "xyzw")) for a in ax]
    got = fields(pose, *axes)
    want = np.array([[m.ros_msg.pose.pose.position.x, m.ros_msg.pose.pose.position.y, m.ros_msg.pose.pose.position.z,
                      m.ros_msg.pose.pose.orientation.x, m.ros_msg.pose.pose.orientation.y,
                      m.ros_msg.pose.pose.orientation.z, m.ros_msg.pose.pose.orientation.w] for m in ref])
    assert np.array_equal(got, want)  # the same doubles
    tum = np.loadtxt(exported["tum"])
    assert np.abs(got - tum[:, 1:]).max() < 0.6e-9 and np.abs(t * 1e-9 - tum[:, 0]).max() < 0.6e-6
    cov = pose.field("pose").field("covariance")
    assert cov[len(ref) - 1].as_py() == list(ref[-1].ros_msg.pose.covariance)
    assert set(pose.field("header").field("frame_id").to_pylist()) == {"camera0"}

    # IMU: sensor_msgs/msg/Imu is decoded semantically into six scalar series (gyroscope, accelerometer),
    # the frame id into a CoordinateFrame; the covariances are left out.
    t, scalars = rerun_column(rerun_chunks, "/oitrack/imu", "Scalars:scalars", per_row=6)
    dec = _core.decode(exported["stream"].read_bytes(), len(rail_scenario.rig["cameras"]))
    assert np.abs(t * 1e-9 - np.asarray(dec["imu_t"])).max() < 1e-9
    imu = np.asarray(scalars.flatten()).reshape(-1, 6)
    assert np.array_equal(imu[:, :3], dec["imu_gyro"] * rail_scenario.rig["imu"]["gyro_scale"])
    assert np.array_equal(imu[:, 3:], dec["imu_accel"] * rail_scenario.rig["imu"]["accel_scale"])
    _, frame = rerun_column(rerun_chunks, "/oitrack/imu", "CoordinateFrame:frame")
    assert set(frame.to_pylist()) == {mcapio.IMU_FRAME}
    names = {n for c in rerun_chunks if c.entity_path == "/oitrack/imu" and c.is_static
             and "SeriesLines:names" in c.to_record_batch().schema.names
             for n in c.to_record_batch().column("SeriesLines:names").flatten().to_pylist()}
    assert names == {f"{s}/{a}" for s in ("gyroscope", "accelerometer") for a in "xyz"}

    # oitrack_msgs: reflected too. Status words pose by pose, blobs frame by frame, every raw chunk.
    _, status = rerun_column(rerun_chunks, "/oitrack/pose_status", "oitrack_msgs.msg.PoseStatus:message")
    assert status.field("name").to_pylist() == [line.split()[1] for line in exported["status"].read_text().splitlines()]
    _, blobs = rerun_column(rerun_chunks, "/oitrack/blobs", "oitrack_msgs.msg.Blobs:message")
    assert blobs.field("x").to_pylist() == [list(m.ros_msg.x) for m in msgs["/oitrack/blobs"]]
    assert blobs.field("camera").to_pylist() == [list(m.ros_msg.camera) for m in msgs["/oitrack/blobs"]]
    _, raw = rerun_column(rerun_chunks, "/oitrack/raw", "oitrack_msgs.msg.RawChunk:message")
    chunks = [bytes(b) for b in raw.field("data").to_pylist()]
    # Raw chunks can share a log time (several per IMU frame): compare them as a multiset.
    assert sorted(chunks) == sorted(bytes(m.ros_msg.data) for m in msgs["/oitrack/raw"])
    assert sum(map(len, chunks)) == exported["stream"].stat().st_size

    # The rig attachment.
    att = [c.to_record_batch() for c in rerun_chunks if c.entity_path == "/__mcap_attachments"]
    assert len(att) == 1 and bytes(att[0].column("data").flatten()[0].as_py()) == exported["rig"].read_bytes()


def test_pose_covariance_per_error_definition(rail_scenario: Any) -> None:
    """The rotation block in rad² about camera 0's axes, whatever the estimator's attitude error."""
    from scipy.spatial.transform import Rotation

    sc = rail_scenario
    riekf = oitrack.replay(sc.rig_json, sc.stream, "riekf")
    mekf = oitrack.replay(sc.rig_json, sc.stream, "mekf")
    i = len(mekf) // 2
    c = mcapio.pose_covariance(mekf)[i]
    r = Rotation.from_quat(mekf.q[i]).as_matrix()
    assert np.allclose(c[3:, 3:], r @ np.diag(mekf.cov_diag[i, 6:9]) @ r.T, rtol=1e-12, atol=0)
    assert np.allclose(np.linalg.eigvalsh(c[3:, 3:]), np.sort(mekf.cov_diag[i, 6:9]), rtol=1e-9)
    assert np.array_equal(np.diag(c)[:3], mekf.cov_diag[i, 0:3])
    # The same data through both filters: the same attitude uncertainty once riekf's half-angle δ is
    # turned into a rotation (its raw variances are a quarter of the MEKF's).
    j = int(np.searchsorted(riekf.t, mekf.t[i]))
    ratio = np.trace(mcapio.pose_covariance(riekf)[j][3:, 3:]) / np.trace(c[3:, 3:])
    assert 0.95 < ratio < 1.05, ratio
