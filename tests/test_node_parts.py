"""Node parts without a network: config, gpsd decoding, the streaming recorder, DDS types."""

from __future__ import annotations

import json
import math
import tomllib

import pytest

from node_support import read_bag
from orchardnav.errors import UserError
from orchardnav.node.config import NodeConfig, defaults_toml, load_config, parse_set


def test_print_config_round_trips(tmp_path) -> None:
    text = defaults_toml()
    assert NodeConfig.model_validate(tomllib.loads(text)) == NodeConfig()
    p = tmp_path / "node.toml"
    p.write_text("[watchdog]\nfix_max_age = 0.3\n[node]\nrate_hz = 50.0\n")
    cfg = load_config(
        p, {"node.rate_hz": 10.0, **parse_set(["dds.domain_id=7", "gnss.url=tcp://h:1"])}
    )
    assert cfg.watchdog.fix_max_age == 0.3 and cfg.node.rate_hz == 10.0  # flags win
    assert cfg.dds.domain_id == 7 and cfg.gnss.url == "tcp://h:1"


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[watchdog]\nfix_max_age = -1\n", "[watchdog] fix_max_age"),
        ("[node]\ncolour = 1\n", "[node] colour"),
        ("[weather]\nrain = 1\n", "weather"),
        ("[dds]\nros_distro = 'rolling'\n", "[dds] ros_distro"),
        ("x = = 1\n", "TOML syntax"),
    ],
)
def test_bad_parameter_file_names_the_key(tmp_path, text: str, needle: str) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(UserError, match=r".*") as e:
        load_config(p)
    assert needle in str(e.value) and str(p) in str(e.value)


def test_gpsd_decoder_merges_tpv_of_one_time_and_counts_bad_lines() -> None:
    from orchardnav.node.events import Bad, GnssEpoch, Heading
    from orchardnav.node.transports.gpsd import GpsdDecoder

    d = GpsdDecoder(idle=0.05)
    lines = [
        {"class": "TPV", "mode": 2, "status": 3, "time": "T1", "lat": 48.1, "lon": 8.9},
        {"class": "TPV", "mode": 3, "status": 3, "time": "T1", "lat": 48.1, "lon": 8.9,
         "altHAE": 466.6, "eph": 0.049},
        {"class": "TPV", "mode": 1, "time": "T2"},
        {"class": "ATT", "heading": 90.0},
        {"class": "TPV", "mode": 3, "status": 4, "time": "T3", "lat": 48.2, "lon": "nan"},
    ]  # fmt: skip
    data = b"".join(json.dumps(x).encode() + b"\n" for x in lines) + b"{not json\n"
    evs = d.feed(data, 1.0) + d.close()
    eps = [e for e in evs if isinstance(e, GnssEpoch)]
    assert len(eps) == 1 and eps[0].fix == 4 and eps[0].height == 466.6
    assert math.isclose(eps[0].h_acc, 0.049 / 2.45)
    assert next(e for e in evs if isinstance(e, Heading)).yaw == pytest.approx(0.0, abs=1e-12)
    assert sorted(e.reason for e in evs if isinstance(e, Bad)) == ["malformed", "non_finite"]


def test_recorder_streams_and_rotates(tmp_path) -> None:
    from orchardnav.node.recorder import StreamRecorder

    target = tmp_path / "rec.mcap"
    starts = []
    rec = StreamRecorder(target, max_seconds=1.0, on_rotate=lambda r: starts.append(r.index))
    for k in range(30):
        t = 100.0 + k * 0.1
        rec.navsatfix(t, 46.0, 11.0, 200.0, 4, 0.01, reported=True)
        rec.commands(t, 1.0, 1.0)
    rec.close()
    files = rec.files
    assert files[0] == target and len(files) == 3 and starts == [1, 2]
    counts = [len(read_bag(f)["/gnss/fix"]) for f in files]
    assert sum(counts) == 30 and counts[0] == 10
    assert not list(tmp_path.glob("*.recording"))


def test_generated_dds_types_give_rosbags_cdr_bytes() -> None:
    pytest.importorskip("cyclonedds", reason="cyclonedds (orchardnav[ros2]) not installed")
    import numpy as np

    from orchardnav.node.transports.dds import idl_type, typestore

    for distro in ("humble", "jazzy", "kilted"):
        ts = typestore(distro)
        T = ts.types
        hdr = T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=5, nanosec=7), frame_id="base_link"
        )
        msg = T["sensor_msgs/msg/JointState"](
            header=hdr, name=["left_sprocket_joint", "right_sprocket_joint"],
            position=np.zeros(0), velocity=np.array([1.5, -2.0]), effort=np.zeros(0),
        )  # fmt: skip
        raw = bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
        cls = idl_type(ts, "sensor_msgs/msg/JointState")
        assert cls.__idl_typename__ == "sensor_msgs::msg::dds_::JointState_"
        assert cls.deserialize(raw).serialize() == raw
