"""Every built-in method passes the plugin conformance kit (Atari by default; driving marked slow)."""

import pytest

from gabril_bench import registry
from gabril_bench.testing import check_method

METHODS = ["bc", "visarl", "agil", "contrastive", "cgl", "gril", "gabril", "gmd", "gmd+gabril", "oreo",
           "oreo+gabril"]
ATARI_ONLY = {"oreo", "oreo+gabril"}


def _marked(names):
    # GMD and GMD+GABRIL once normalised over the evaluation batch and failed the batch-independence check;
    # they normalise per sample at evaluation now (issue 13 item 1), so every method must pass it.
    return list(names)


def test_all_paper_methods_registered_in_paper_order():
    specs = [s for s in registry.methods.all() if s.name in METHODS]
    assert [s.name for s in specs] == METHODS
    assert [s.label for s in specs] == ["BC", "ViSaRL", "AGIL", "Contrastive", "CGL", "GRIL", "GABRIL", "GMD",
                                        "GMD + GABRIL", "OREO", "OREO + GABRIL"]
    fam = {s.name: s.family for s in specs}
    assert {n for n, f in fam.items() if f == "architecture"} == {"visarl", "agil"}
    assert {n for n, f in fam.items() if f == "regularization"} == {"contrastive", "cgl", "gril", "gabril"}
    assert {n for n, f in fam.items() if f == "dropout"} == {"gmd", "gmd+gabril", "oreo", "oreo+gabril"}
    for s in specs:
        assert ("driving" in s.requirements.domains) == (s.name not in ATARI_ONLY), s.name


def test_requirements_declared_honestly():
    req = {s.name: s.requirements for s in registry.methods.all()}
    for name in ("visarl", "agil", "gmd", "gmd+gabril"):
        assert req[name].gaze_predictor and req[name].test_gaze_predictor, name
    for name in ("contrastive", "cgl", "gril", "gmd+gabril", "oreo+gabril"):
        assert req[name].train_gaze, name
    for name in ("visarl", "agil", "gmd", "oreo"):
        assert not req[name].train_gaze, name
    assert req["oreo"].vqvae and req["oreo+gabril"].vqvae
    # Teacher-target combinations add the predictor (and read no human gaze unless GMD uses human masks).
    og = registry.methods.get("oreo+gabril")
    r = og.load().requirements_for(og.params.resolve({"target": "teacher"}))
    assert r.gaze_predictor and not r.train_gaze
    gg = registry.methods.get("gmd+gabril")
    r = gg.load().requirements_for(gg.params.resolve({"target": "teacher"}))
    assert r.gaze_predictor and not r.train_gaze
    r = gg.load().requirements_for(gg.params.resolve({"target": "teacher", "gmd_source": "human"}))
    assert r.train_gaze


@pytest.mark.parametrize("name", _marked(METHODS))
def test_conformance_atari(name):
    report = check_method(name, domain="atari", steps=2, batch_size=8)
    assert len(report.losses) == 2


@pytest.mark.slow
@pytest.mark.parametrize("name", _marked([m for m in METHODS if m not in ATARI_ONLY]))
def test_conformance_driving(name):
    check_method(name, domain="driving", steps=2, batch_size=4)


@pytest.mark.slow  # the same code paths have unit tests; these add the full kit on each variant
@pytest.mark.parametrize("name,params", [pytest.param("gmd", {"placement": "encoder"}),
                                         ("gmd", {"normalize": "per-sample"}),
                                         ("cgl", {"mode": "gabril-kl"}),
                                         pytest.param("gmd+gabril", {"target": "teacher"}),
                                         ("contrastive", {"blur_stack_axis": False})])
def test_conformance_atari_variants(name, params):
    check_method(name, domain="atari", params=params, steps=2, batch_size=8)
