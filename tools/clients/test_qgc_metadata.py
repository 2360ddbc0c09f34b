"""QGroundControl's component metadata download, replayed with pymavlink (no QGC binary here).

As QGC's ComponentInformationManager / RequestMetaDataTypeStateMachine do it: REQUEST_MESSAGE
COMPONENT_METADATA (397) for the general file's CRC and mftp:// URI; the file over MAVLink FTP
as its FTPManager reads one (ResetSessions, OpenFileRO of the URI's path with the slash kept,
BurstReadFile, ReadFile for what a burst missed, TerminateSession); "metadataTypes" gives the
parameter file's URI and CRC (QGC files its cache under the CRC); the parameter file, version 1,
is what QGC then shows instead of its bundled PX4 metadata. The test fails if QGC would fall
back to its bundled metadata or show FTC_MODE without its description, enum names or units."""

import json
import struct
import time

from conftest import Sitl
from pymavlink import mavutil
from test_qgc_connect import Qgc

M = mavutil.mavlink
OPEN_RO, READ, BURST, TERMINATE, RESET, ACK, NAK = 4, 5, 15, 1, 2, 128, 129
NAK_EOF = 6


def crc32_part(data, crc=0):
    """PX4's crc32part (CRC-32 without inversions), the CRC its metadata files are announced with."""
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xEDB88320 if crc & 1 else crc >> 1
    return crc


def component_metadata(msg):
    """(file_crc, uri) of COMPONENT_METADATA, decoded or (pymavlink 2.4's dialect) from the frame."""
    if msg.get_type() == "COMPONENT_METADATA":
        return msg.file_crc, msg.uri
    frame = bytes(msg.data)
    payload = frame[10:10 + frame[1]].ljust(108, b"\0")
    _, crc = struct.unpack("<II", payload[:8])
    return crc, payload[8:108].split(b"\0")[0].decode()


class Ftp:
    """QGC's FTPManager download, one session."""

    def __init__(self, q):
        self.q, self.seq = q, 0

    def send(self, opcode, session=0, offset=0, data=b"", size=None):
        self.seq = (self.seq + 1) & 0xFFFF
        size = len(data) if size is None else size
        payload = struct.pack("<HBBBBBBI", self.seq, session, opcode, size, 0, 0, 0, offset) + data
        self.q.m.mav.file_transfer_protocol_send(0, 1, 1, payload.ljust(251, b"\0"))

    def replies(self, timeout):
        """The FTP replies logged from now on, decoded, until `timeout` passes quietly."""
        start, got, end = len(self.q.log), [], time.monotonic() + timeout
        while time.monotonic() < end:
            self.q.pump(0.02)
            for _, m in self.q.log[start:]:
                if m.get_type() == "FILE_TRANSFER_PROTOCOL":
                    raw = bytes(m.payload)
                    seq, session, opcode, size, req, burst_done, _, offset = struct.unpack("<HBBBBBBI", raw[:12])
                    got.append((opcode, req, burst_done, offset, raw[12:12 + size]))
                    end = time.monotonic() + 0.3
            start = len(self.q.log)
            if got and got[-1][0] in (ACK, NAK) and got[-1][1] != BURST:
                break
            if got and (got[-1][2] or (got[-1][0] == NAK and got[-1][1] == BURST)):
                break
        return got

    def download(self, uri):
        assert uri.startswith("mftp://"), uri
        path = uri[len("mftp:/"):]  # QGC keeps the slash of "://"
        self.send(RESET)
        self.replies(1.0)
        self.send(OPEN_RO, data=path.encode())
        opened = self.replies(2.0)
        assert opened and opened[-1][0] == ACK, f"OpenFileRO {path}: {opened}"
        size = struct.unpack("<I", opened[-1][4][:4])[0]
        chunks = {}
        self.send(BURST, size=239)
        for opcode, _, _, offset, data in self.replies(5.0):
            if opcode == ACK:
                chunks[offset] = data
        # ReadFile for the gaps a burst left (a lost datagram), as QGC fills them.
        offset = 0
        while offset < size:
            if offset not in chunks:
                self.send(READ, offset=offset, size=239)
                r = [x for x in self.replies(2.0) if x[0] == ACK and x[3] == offset]
                assert r, f"{path}: no data at {offset}"
                chunks[offset] = r[0][4]
            offset += len(chunks[offset])
        self.send(TERMINATE)
        self.replies(0.5)
        data = b"".join(chunks[o] for o in sorted(chunks))
        assert len(data) == size, (len(data), size)
        return data


def test_qgroundcontrol_downloads_the_parameter_metadata_and_finds_ftc_modes_names_and_units(tmp_path):
    sitl = Sitl(["udpin:127.0.0.1:0"], tmp_path, speed=1.0)
    port = sitl.port()
    try:
        q = Qgc(port)
        q.pump(0.1)
        assert q.until(lambda x: x.get_type() == "HEARTBEAT", 5) is not None
        result, msg = q.request_message(397)
        assert result == M.MAV_RESULT_ACCEPTED and msg is not None, "COMPONENT_METADATA not answered"
        general_crc, uri = component_metadata(msg)
        ftp = Ftp(q)
        general = ftp.download(uri)
        assert crc32_part(general) == general_crc, "the general file's CRC (QGC's cache key)"
        g = json.loads(general)
        assert g["version"] == 1
        [param_type] = [t for t in g["metadataTypes"] if t["type"] == 1]  # COMP_METADATA_TYPE_PARAMETER
        data = ftp.download(param_type["uri"])
        assert crc32_part(data) == param_type["fileCrc"]
        meta = json.loads(data)
        assert meta["version"] == 1, "QGC 4.4's CompInfoParam reads version 1 only"
        by_name = {p["name"]: p for p in meta["parameters"]}
        ftc = by_name["FTC_MODE"]
        assert ftc["type"] == "Int32" and ftc["shortDesc"] == "FTC strategy" and "fault-tolerant" in ftc["longDesc"]
        assert [v["description"] for v in ftc["values"]] == ["STSMC", "Multiplexing", "Adaptive (ASMCA)"]
        assert by_name["TRJ_MAX_VEL"]["units"] == "m/s"
        # Every parameter served has its metadata (QGC uses this file instead of its own).
        mark = len(q.log)
        q.m.mav.param_request_list_send(1, 0)
        q.pump(3.0)
        served = {p.param_id for _, p in q.log[mark:] if p.get_type() == "PARAM_VALUE"} - {"_HASH_CHECK"}
        assert served and not served - set(by_name), f"served without metadata: {served - set(by_name)}"
        # The deprecated COMPONENT_INFORMATION names the same general file.
        result, _ = q.request_message(395)
        assert result == M.MAV_RESULT_ACCEPTED
    finally:
        sitl.stop()
