"""Live NMEA/UBX over TCP into ``orchardnav node`` (a real socket on 127.0.0.1)."""

from __future__ import annotations

import time

import pytest

from node_support import DATA, TcpStream, gga, hdt, nmea, read_bag, start_node, stop, wait_for
from orchardnav.node.events import Bad, GnssEpoch
from orchardnav.node.transports.nmea_stream import StreamDecoder

GARBAGE = [b"\x00\xff\xfe", b"junk text\r\n", b"$GPGGA,bad*00\r\n", b"\xb5\x62\x01", b"\r\n\r\n"]


def _epochs(events: list) -> list[GnssEpoch]:
    return [e for e in events if isinstance(e, GnssEpoch)]


def test_decoder_resyncs_on_garbage_between_sentences() -> None:
    d = StreamDecoder("gnss", idle=0.05)
    evs: list = []
    for k in range(20):
        chunk = gga(3600.0 + k * 0.1, 46.0 + k * 1e-6, 11.0) + hdt(90.0) + GARBAGE[k % 5]
        # fed in odd-sized pieces, as a socket delivers them
        for i in range(0, len(chunk), 7):
            evs += d.feed(chunk[i : i + 7], k * 0.1)
    evs += d.close()
    eps = _epochs(evs)
    assert len(eps) == 20
    assert [round(e.lat, 6) for e in eps] == [round(46.0 + k * 1e-6, 6) for k in range(20)]
    assert all(e.fix == 4 and abs(e.heading) < 1e-9 for e in eps)  # azimuth 90 = yaw 0
    bad = sum(e.n for e in evs if isinstance(e, Bad))
    assert bad > 0 and d.counts["checksum"] >= 1


def test_decoder_on_a_real_log_matches_the_file_reader() -> None:
    from orchardnav.io import read_log

    p = DATA / "gpsd-skytraq-px1172rh-dual-antenna.nmea"
    data = p.read_bytes()
    d = StreamDecoder("gnss")
    evs: list = []
    for i in range(0, len(data), 64):
        evs += d.feed(data[i : i + 64], i * 1e-4)
    evs += d.close()
    eps = _epochs(evs)
    log = read_log(p)
    assert len(eps) == len(log)
    for e, i in zip(eps, range(len(log)), strict=True):
        assert e.fix == int(log.fix[i])
        assert abs(e.lat - float(log.lat[i])) < 1e-12
        assert abs(e.heading - float(log.heading[i])) < 1e-12


def test_decoder_reads_ubx_interleaved_with_nmea() -> None:
    from pyubx2 import GET, UBXMessage

    pvt = UBXMessage(
        "NAV", "NAV-PVT", GET, iTOW=1000, fixType=3, gnssFixOk=1, carrSoln=2,
        lat=46.1, lon=11.2, height=200000, hAcc=14,
    ).serialize()  # fmt: skip
    d = StreamDecoder("gnss")
    evs = d.feed(nmea("GPTXT,01,01,02,u-blox ag") + pvt + b"\x00garbage", 0.0)
    evs += d.feed(gga(100.0, 46.0, 11.0), 0.1)  # another epoch: flushes the UBX one
    evs += d.close()
    eps = _epochs(evs)
    assert len(eps) == 2
    assert eps[0].fix == 4 and abs(eps[0].lat - 46.1) < 1e-7 and abs(eps[0].h_acc - 0.014) < 1e-9


def test_tcp_stream_with_garbage_every_gga_recorded_sigint_exit_0(tmp_path) -> None:
    srv = TcpStream()
    bag = tmp_path / "live.mcap"
    node = start_node(
        ["--gnss", f"tcp://127.0.0.1:{srv.port}", "--record", str(bag), "--rate", "20"],
        tmp_path,
    )
    sent: list[float] = []
    try:
        assert wait_for(srv.accepted.is_set, 20.0), "node did not connect"
        for k in range(40):
            lat = 46.0 + k * 2e-7
            srv.send(GARBAGE[k % 5] + gga(36000.0 + k * 0.05, lat, 11.0) + GARBAGE[(k + 2) % 5])
            sent.append(lat)
            time.sleep(0.05)
        time.sleep(0.4)
        assert node.poll() is None, "node died"
        rc, out, err = stop(node)
    finally:
        if node.poll() is None:
            stop(node)
        srv.close()
    assert rc == 0, err
    assert "Traceback" not in err and "Traceback" not in out
    msgs = read_bag(bag)
    fixes = [m for _, m in msgs["/gnss/fix"]]
    assert len(fixes) == len(sent)
    assert [round(f.latitude, 9) for f in fixes] == [round(v, 9) for v in sent]
    assert all(f.status.status == 2 for f in fixes)  # RTK (GBAS)
    cmds = msgs["/track_controller/commands"]
    assert len(cmds) > 10
    assert list(cmds[-1][1].data) == [0.0, 0.0]  # the final zero command
    assert cmds[-1][0] >= max(t for t, _ in msgs["/gnss/fix"])


@pytest.mark.parametrize("url", ["tcp://127.0.0.1:1", "serial:///dev/does-not-exist?baud=9600"])
def test_unreachable_receiver_is_counted_and_retried(tmp_path, url: str) -> None:
    pytest.importorskip("serial", reason="pyserial (orchardnav[serial]) not installed")
    bag = tmp_path / "r.mcap"
    node = start_node(["--gnss", url, "--record", str(bag), "--duration", "2.5"], tmp_path)
    try:
        node.wait(30)
    finally:
        rc, _out, err = stop(node)
    assert rc == 0, err
    msgs = read_bag(bag)
    from node_support import diag_values

    vals = diag_values(msgs["/diagnostics"][-1][1])
    assert int(vals["bad.gnss.connect_failed"]) >= 2  # retried with back-off
