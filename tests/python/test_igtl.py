"""oitrack-rt --igtl: OpenIGTLink TRANSFORM messages with the pose status, as PLUS sends it.

Header version 2 with metadata ``TransformStatus`` (OK for OK and COASTING poses, INVALID
for INVALID ones) and ``OitrackStatus`` (the exact status). Checked two ways: with pyigtl's
client (what a user runs), and byte by byte with a raw socket (header version, body size,
CRC-64, extended header, metadata header) for every message.
"""
from __future__ import annotations

import os
import socket
import struct
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from oitrack import sim
from oitrack.emulate import scan_frames

from test_rt import RT, igtl_port, make_case, parse_poses, summary_number

pyigtl = pytest.importorskip("pyigtl")
crcmod = pytest.importorskip("crcmod")


def _igtl_built() -> bool:
    return RT is not None and "--igtl" in subprocess.run([RT, "--help"], capture_output=True, text=True).stdout


pytestmark = pytest.mark.skipif(not _igtl_built(), reason="oitrack-rt without --igtl")

CRC64 = crcmod.mkCrcFun(0x142F0E1EBA9EA3693, rev=False, initCrc=0, xorOut=0)  # ECMA-182, as OpenIGTLink


@pytest.fixture(scope="module")
def occl(tmp_path_factory):
    # Tracked, then markers hidden for 1.5 s (beyond --coast-limit 0.3: INVALID), then tracked again.
    return make_case(tmp_path_factory.mktemp("igtl"), "occl", kind="rail", duration=7.0, seed=7,
                     occlusions=[sim.Occlusion(3.0, 4.5)])


class RawClient:
    """Reads every message from the server and checks its framing."""

    def __init__(self, port: int):
        self.s = socket.create_connection(("127.0.0.1", port))
        self.s.settimeout(0.2)
        self.buf = b""
        self.msgs: list[dict] = []
        self.done = threading.Event()
        self.th = threading.Thread(target=self._run, daemon=True)
        self.th.start()

    def _run(self):
        while True:
            try:
                chunk = self.s.recv(1 << 16)
            except socket.timeout:
                if self.done.is_set():
                    break
                continue
            if not chunk:
                break
            self.buf += chunk
            self._parse()

    def _parse(self):
        while len(self.buf) >= 58:
            body_size = struct.unpack(">Q", self.buf[42:50])[0]
            if len(self.buf) < 58 + body_size:
                return
            raw, self.buf = self.buf[: 58 + body_size], self.buf[58 + body_size :]
            self.msgs.append(decode(raw))

    def stop(self):
        self.done.set()
        self.th.join(10)
        self.s.close()


def decode(raw: bytes) -> dict:
    """One message, its framing checked against the protocol (header version 2)."""
    version, mtype, device, sec, frac, body_size, crc = struct.unpack(">H12s20sIIQQ", raw[:58])
    body = raw[58:]
    assert version == 2
    assert len(body) == body_size
    assert crc == CRC64(body), "CRC-64 of the body"
    ext_size, meta_header_size, meta_size, msg_id = struct.unpack(">HHII", body[:12])
    assert ext_size == 12
    content = body[ext_size : len(body) - meta_header_size - meta_size]
    assert len(content) == 48  # TRANSFORM: 12 float32
    meta = body[len(body) - meta_header_size - meta_size :]
    (count,) = struct.unpack(">H", meta[:2])
    assert meta_header_size == 2 + 8 * count
    entries = [struct.unpack(">HHI", meta[2 + 8 * i : 10 + 8 * i]) for i in range(count)]
    data = meta[meta_header_size:]
    assert sum(k + v for k, _, v in entries) == meta_size == len(data)
    md, off = {}, 0
    for key_size, encoding, value_size in entries:
        assert encoding == 3  # US-ASCII
        key = data[off : off + key_size].decode("ascii")
        md[key] = data[off + key_size : off + key_size + value_size].decode("ascii")
        off += key_size + value_size
    # pyigtl's own parser reads the same message.
    header = pyigtl.MessageBase.parse_header(raw[:58])
    m = pyigtl.MessageBase.create_message(header["message_type"])
    m.unpack(header, body)
    assert m.metadata == md
    f = struct.unpack(">12f", content)
    mat = np.eye(4)
    mat[:3, :3] = np.array(f[:9]).reshape(3, 3).T  # column-major: R11 R21 R31 R12 …
    mat[:3, 3] = f[9:]
    np.testing.assert_allclose(np.array(m.matrix, dtype=float), mat, atol=1e-6)
    return dict(type=mtype.rstrip(b"\0").decode(), device=device.rstrip(b"\0").decode(), t=sec + frac / 2**32,
                id=msg_id, meta=md, matrix=mat)


def run_server(case, tmp_path: Path, *extra: str, pyigtl_client: bool = True):
    """Runs oitrack-rt on a FIFO fed at ~8× real time; returns (rc, poses, status rows, stderr,
    raw messages, pyigtl messages)."""
    fifo, st = tmp_path / "in", tmp_path / "status.txt"
    os.mkfifo(fifo)
    p = subprocess.Popen([RT, "--rig", str(case.rig), "--input", str(fifo), "--igtl", "127.0.0.1:0",
                          "--coast-limit", "0.3", "--status", str(st), *extra],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sampled = []
    try:
        port, head = igtl_port(p)
        raw = RawClient(port)
        client = pyigtl.OpenIGTLinkClient("127.0.0.1", port) if pyigtl_client else None
        done = threading.Event()
        device = extra[extra.index("--igtl-device") + 1] if "--igtl-device" in extra else "ToolToReference"

        def poll():
            while not done.is_set():
                msg = client.wait_for_message(device, timeout=0.05)
                if msg is not None:
                    sampled.append(msg)

        th = threading.Thread(target=poll)
        if client is not None:
            th.start()
            for _ in range(200):
                if client.is_connected():
                    break
                time.sleep(0.01)
        time.sleep(0.3)  # both clients accepted
        data = case.stream.read_bytes()
        frames = list(scan_frames(data))
        with open(fifo, "wb") as w:
            step = 40  # ~ 0.1 s of stream every 12 ms
            for i in range(0, len(frames), step):
                chunk = frames[i : i + step]
                w.write(data[chunk[0].start : chunk[-1].end])
                w.flush()
                time.sleep(0.012)
        out, err = p.communicate(timeout=60)
        time.sleep(0.3)
        done.set()
        if client is not None:
            th.join()
            client.stop()
        raw.stop()
    finally:
        if p.poll() is None:
            p.kill()
    rows = [ln.split(" ") for ln in st.read_text().splitlines()]
    return p.returncode, parse_poses(out), rows, head + err, raw.msgs, sampled


def expected_matrix(row: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(row[4:8]).as_matrix()
    m[:3, 3] = row[1:4] * 1000.0  # millimetres
    return m


def test_transforms_carry_the_status_as_plus_does(tmp_path, occl):
    rc, poses, rows, err, msgs, sampled = run_server(occl, tmp_path)
    assert rc == 0, err
    assert len(rows) == len(poses) > 1000
    status_at = {round(float(t), 6): s for t, s in rows}
    by_t = {round(row[0], 6): row for row in poses}
    # The raw client got every pose, in order, as a header-version-2 TRANSFORM.
    assert summary_number(err, r"skipped for slow clients (\d+)") == 0
    assert len(msgs) == len(poses)
    assert [m["id"] for m in msgs] == list(range(msgs[0]["id"], msgs[0]["id"] + len(msgs)))
    seen = set()
    for m in msgs:
        assert m["type"] == "TRANSFORM" and m["device"] == "ToolToReference"
        t = round(m["t"], 6)
        row = by_t[t]
        np.testing.assert_allclose(m["matrix"], expected_matrix(row), atol=0.01)
        st = status_at[t]
        assert m["meta"] == {"TransformStatus": "INVALID" if st == "INVALID" else "OK", "OitrackStatus": st}
        seen.add(st)
    # pyigtl's client (it keeps the newest message only: a sample of the stream).
    assert len(sampled) > 10
    for msg in sampled:
        assert msg.header_version == 2
        t = round(msg.timestamp, 6)
        st = status_at[t]
        assert msg.metadata["OitrackStatus"] == st
        assert msg.metadata["TransformStatus"] == ("INVALID" if st == "INVALID" else "OK")
        np.testing.assert_allclose(np.array(msg.matrix, dtype=float), expected_matrix(by_t[t]), atol=0.01)
    assert "INVALID" in seen
    assert "OK" in seen


def test_valid_only_and_device_name(tmp_path, occl):
    rc, poses, rows, err, msgs, _ = run_server(occl, tmp_path, "--igtl-valid-only", "--igtl-device", "Needle",
                                               pyigtl_client=False)
    assert rc == 0, err
    assert "device 'Needle', valid poses only" in err
    valid = [(round(float(t), 6), s) for t, s in rows if s != "INVALID"]
    n_invalid = len(rows) - len(valid)
    # Exactly the poses whose TransformStatus is OK (OK and COASTING), nothing else.
    assert [(round(m["t"], 6), m["meta"]["OitrackStatus"]) for m in msgs] == valid
    assert all(m["device"] == "Needle" and m["meta"]["TransformStatus"] == "OK" for m in msgs)
    assert summary_number(err, r"INVALID not sent (\d+)") == n_invalid > 0
