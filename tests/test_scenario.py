"""Scenario TOML validation and built-ins."""

import tomllib

import pytest

from orchardnav.errors import UserError
from orchardnav.sim.build import build_path
from orchardnav.sim.scenario import builtin_names, builtin_text, load_scenario, parse_scenario


def test_builtins_load_and_show_round_trips():
    assert {"vineyard", "straight", "circle"} <= set(builtin_names())
    for n in builtin_names():
        sc = load_scenario(n)
        assert sc.name == n
        assert parse_scenario(tomllib.loads(builtin_text(n)), n) == sc
        assert build_path(sc.route).length > 50


def test_vineyard_builtin_is_the_papers_route():
    sc = load_scenario("vineyard")
    p = build_path(sc.route)
    assert 470 < p.length < 490
    assert p.radius_violations(sc.route.r_min) == []


@pytest.mark.parametrize(
    ("toml", "needle"),
    [
        ("speeed = 1.0", "speeed: unknown key"),
        ('speed = "fast"', "speed:"),
        ("[gnss]\nsigma_fixed = -1", "gnss.sigma_fixed"),
        ("[route]\nkind = 'spiral'", "route.kind"),
        ("[sim]\nworld_hz = 33", "sim"),
        ("[[terrain.patches]]\nx = [5, 1]\ny = [0, 1]\nsoil = 'wet'", "terrain.patches.0"),
        ("[[terrain.patches]]\nx = [0, 1]\ny = [0, 1]\nsoil = 'mud'", "terrain.patches.0.soil"),
        ("[terrain]\nground = 'sand'", "terrain.ground"),
    ],
)
def test_bad_values_name_the_file_and_field(tmp_path, toml, needle):
    f = tmp_path / "bad.toml"
    f.write_text(toml)
    with pytest.raises(UserError) as ei:
        load_scenario(str(f))
    msg = str(ei.value)
    assert str(f) in msg and needle in msg and "\n" not in msg


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(UserError, match="no such scenario"):
        load_scenario(str(tmp_path / "nope.toml"))
    f = tmp_path / "broken.toml"
    f.write_text("[route\n")
    with pytest.raises(UserError, match="invalid TOML"):
        load_scenario(str(f))
