"""The node's link table (node/links.py): which links a config opens, and their factories."""

from __future__ import annotations

import importlib

import pytest

from orchardnav.errors import UserError
from orchardnav.node import links as L
from orchardnav.node.config import NodeConfig


def _cfg(**kw: str | bool) -> NodeConfig:
    c = NodeConfig()
    c.gnss.url = str(kw.get("gnss", ""))
    c.dds.enabled = bool(kw.get("dds", False))
    c.can.bus = str(kw.get("can", ""))
    c.can.encoder_message = str(kw.get("encoders", ""))
    return c


def test_every_link_factory_exists() -> None:
    for name, spec in L.LINKS.items():
        module, _, fn = spec.factory.partition(":")
        assert callable(getattr(importlib.import_module(module), fn)), name


@pytest.mark.parametrize(
    ("kw", "wanted", "encoders"),
    [
        ({"gnss": "tcp://h:1"}, ["stream"], False),
        ({"gnss": "serial:///dev/ttyUSB0?baud=115200"}, ["stream"], False),
        ({"gnss": "gpsd://h:2947"}, ["gpsd"], False),
        ({"dds": True}, ["dds"], True),
        ({"gnss": "tcp://h:1", "can": "virtual:x"}, ["can", "stream"], False),
        ({"gnss": "tcp://h:1", "can": "virtual:x", "encoders": "SPD"}, ["can", "stream"], True),
    ],
)
def test_the_config_picks_the_links(kw, wanted, encoders) -> None:
    cfg = _cfg(**kw)
    assert [n for n, s in L.LINKS.items() if s.wanted(cfg)] == wanted
    assert L.has_encoders(cfg) is encoders
    L.check_sources(cfg)


def test_a_config_without_a_source_or_with_an_unknown_scheme_is_a_user_error() -> None:
    with pytest.raises(UserError, match="no GNSS input"):
        L.check_sources(_cfg())
    with pytest.raises(UserError, match="unknown scheme"):
        L.check_sources(_cfg(gnss="ftp://h/x"))


def test_grid_puts_times_on_whole_control_periods() -> None:
    cfg = NodeConfig()
    cfg.node.rate_hz = 20.0
    ctx = L.LinkContext(cfg, lambda ev: None, lambda: 0.0)
    assert ctx.grid(0.10000000149) == 2 * (1.0 / 20.0)
    assert ctx.grid(0.0) == 0.0
