"""Encoders, the enable and track commands on CAN (python-can virtual bus, in process:
this sandbox has no vcan), GNSS from a TCP receiver stream on 127.0.0.1."""

from __future__ import annotations

import threading
import time

import pytest

can = pytest.importorskip("can", reason="python-can (orchardnav[can]) not installed")
cantools = pytest.importorskip("cantools", reason="cantools (orchardnav[can]) not installed")

from node_support import DATUM, TcpStream, static_epochs, wait_for  # noqa: E402

DBC = """VERSION ""
BU_: NAV DRIVE
BO_ 256 TRACK_SPEED: 4 DRIVE
 SG_ LeftRpm : 0|16@1- (0.1,0) [-3000|3000] "rpm" NAV
 SG_ RightRpm : 16|16@1- (0.1,0) [-3000|3000] "rpm" NAV
BO_ 257 TRACK_CMD: 4 NAV
 SG_ LeftCmdRpm : 0|16@1- (0.1,0) [-3000|3000] "rpm" DRIVE
 SG_ RightCmdRpm : 16|16@1- (0.1,0) [-3000|3000] "rpm" DRIVE
BO_ 258 DEADMAN: 1 DRIVE
 SG_ Pressed : 0|1@1+ (1,0) [0|1] "" NAV
"""


def test_can_encoders_enable_and_commands(tmp_path) -> None:
    from orchardnav.node.app import Node
    from orchardnav.node.config import load_config

    dbc = tmp_path / "tracks.dbc"
    dbc.write_text(DBC)
    route = tmp_path / "line.csv"
    route.write_text("x,y\n0,0\n25,0\n50,0\n")
    db = cantools.database.load_file(str(dbc))
    srv = TcpStream()
    channel = f"orchardnav-test-{time.monotonic_ns()}"
    cfg = load_config(
        None,
        {
            "gnss.url": f"tcp://127.0.0.1:{srv.port}", "node.path": str(route),
            "node.datum": list(DATUM), "node.status": "off", "can.bus": f"virtual:{channel}",
            "can.dbc": str(dbc), "can.encoder_message": "TRACK_SPEED",
            "can.encoder_left_signal": "LeftRpm", "can.encoder_right_signal": "RightRpm",
            "can.encoder_scale": 0.10471975512, "can.command_message": "TRACK_CMD",
            "can.command_left_signal": "LeftCmdRpm", "can.command_right_signal": "RightCmdRpm",
            "can.command_scale": 9.54929658551, "can.enable_message": "DEADMAN",
            "can.enable_signal": "Pressed", "enable.source": "can",
            "record.file": str(tmp_path / "can.mcap"),
        },
    )  # fmt: skip
    node = Node(cfg)
    runner = threading.Thread(target=node.run, kwargs={"install_signals": False}, daemon=True)
    bus = can.Bus(interface="virtual", channel=channel)
    stop = threading.Event()
    pressed = [0]
    cmds: list[tuple[float, dict]] = []
    epochs = static_epochs(1.0, 0.0)

    def drive() -> None:
        enc = db.get_message_by_name("TRACK_SPEED")
        dm = db.get_message_by_name("DEADMAN")
        k = 0
        while not stop.is_set():
            bus.send(
                can.Message(
                    arbitration_id=enc.frame_id,
                    data=enc.encode({"LeftRpm": 0, "RightRpm": 0}),
                    is_extended_id=False,
                )
            )
            bus.send(
                can.Message(
                    arbitration_id=dm.frame_id,
                    data=dm.encode({"Pressed": pressed[0]}),
                    is_extended_id=False,
                )
            )
            if k % 2 == 0:
                srv.send(next(epochs))
            while (m := bus.recv(0.0)) is not None:
                if m.arbitration_id == 257:
                    cmds.append((time.monotonic(), db.decode_message(257, m.data)))
            k += 1
            stop.wait(0.05)

    feeder = threading.Thread(target=drive, daemon=True)
    try:
        runner.start()
        feeder.start()
        assert wait_for(lambda: len(cmds) > 20, 20)
        assert all(c["LeftCmdRpm"] == 0 for _, c in cmds)  # not enabled yet
        t0 = time.monotonic()
        pressed[0] = 1
        assert wait_for(lambda: any(t > t0 and c["LeftCmdRpm"] > 10 for t, c in cmds), 5)
        pressed[0] = 0  # released: zero again
        t1 = time.monotonic() + 0.2
        time.sleep(0.5)
        assert all(c["LeftCmdRpm"] == 0 for t, c in cmds if t > t1)
    finally:
        stop.set()
        feeder.join(2)
        node.stop_event.set()
        runner.join(10)
        bus.shutdown()
        srv.close()
    assert not runner.is_alive()
    assert node.wd.trips >= 1 and node.bad.get("can.undecodable", 0) == 0
