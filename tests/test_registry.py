"""The family registry (issue 21): one declaration per family, read by both
generation and falsification, and the layering of the modules around it
(no import cycle between the campaign spec and the faults, no plotting from
the app layer below it)."""

import copy
import pathlib

import numpy as np
import pytest

from pfs_drake.campaign import falsify, families, registry, spec
from pfs_drake.campaign.families import generate, scenario_list
from pfs_drake.campaign.spec import PathGenConfig, check_campaign, load_campaign

ROOT = pathlib.Path(__file__).resolve().parent.parent
SHIPPED = str(ROOT / "diagrams" / "campaigns" / "crossings.yaml")


def test_every_family_is_declared_once_with_units_and_docs():
    assert spec.FAMILIES == tuple(registry.REGISTRY) == falsify.SEARCHABLE
    assert families.CONFLICT_FAMILIES == tuple(
        n for n in spec.FAMILIES if n != "near_miss"
    )
    fam = load_campaign(SHIPPED).families[0]
    for name, family in registry.REGISTRY.items():
        fam = copy.deepcopy(fam)
        fam.family, fam.shape, fam.offset = name, "mixed", [0.1, 0.3]
        params = family.parameters(fam)
        assert len({q.name for q in params}) == len(params), name
        for q in params:
            assert isinstance(q.unit, str) and q.doc, (name, q.name)
            assert q.lo <= q.hi, (name, q.name)


def recording(values):
    """`values` with its get and sign recording each parameter asked for
    (also the asks of its own place and finish): (values, {name: value})."""
    asked = {}

    def record(ask):
        def wrapped(name):
            asked[name] = ask(name)
            return asked[name]

        return wrapped

    values.get, values.sign = record(values.get), record(values.sign)
    return values, asked


@pytest.mark.parametrize("shape", ["box", "polygon", "mixed"])
@pytest.mark.parametrize("offset", [[0.0, 0.0], [0.1, 0.4]])
def test_generation_and_search_ask_for_the_same_declared_parameters(shape, offset):
    s = copy.deepcopy(load_campaign(SHIPPED))
    s.path = PathGenConfig(length=[2.5, 4.0], segments=2, max_turn_deg=30.0)
    s.families = s.families[:1]
    s.families[0].count = 1
    s.base.plan.grid_points = 100
    check_campaign(s)
    offline = generate(s, 0, 0, 0, scenario_list(s)[0][2]).offline
    rng = np.random.default_rng(5)
    for name in registry.REGISTRY:
        fam = copy.deepcopy(s.families[0])
        fam.family, fam.shape, fam.offset = name, shape, offset
        declared = {q.name: q for q in registry.parameters(fam)}
        drawn, drawn_asked = recording(registry.DrawnValues(rng, fam))
        registry.make_obstacles(fam, offline, drawn)
        x = [0.5 * (q.lo + q.hi) for q in declared.values()]
        searched, searched_asked = recording(registry.VectorValues(fam, x))
        registry.make_obstacles(fam, offline, searched)
        # The footprint's own parameters are read by `footprint` alone.
        assert set(drawn_asked) == set(searched_asked) <= set(declared), name
        for key, v in drawn_asked.items():
            q = declared[key]
            if key.endswith("side") or "sign" in key:
                assert v in (-1.0, 1.0), (name, key)
            else:
                assert q.lo <= v <= q.hi, (name, key)


# The layering of these modules is tests/test_layers.py's (the whole package).
