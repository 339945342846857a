"""eval.transfer without training: the config's checks, GA's failure rule and the paper-ordering verdict (the study
end to end is in test_eval_studies)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from visynth.base.errors import InputError


def _transfer():
    """visynth.eval.transfer, imported by the tests rather than at the top: it imports the trainer and with it
    Lightning (about 3 s of CPU), which every xdist worker would otherwise pay at collection for plain logic."""
    from visynth.eval import transfer

    return transfer


def _domain(name: str, dataset: str = "visynth:/data/a"):
    return _transfer().Domain(name=name, dataset=dataset, sparse=f"{name}_150", train_split="train", eval_split="test")


def _test_set(name: str, clark_evans: float, iabsrel: float = 0.15, scored: int = 10, total: int = 10):
    frames = [
        SimpleNamespace(degenerate=k >= scored, clark_evans=clark_evans, coverage=0.5, n_points=150)
        for k in range(total)
    ]
    summary = SimpleNamespace(means={"iabsrel": iabsrel, "irmse": 50.0})
    return _transfer().HeldOutSet(_domain(name), None, f"{name}_150", [], [], {}, frames, summary)


def _config(**kw):
    domains = (_domain("xivo"), _domain("vins"))
    return _transfer().TransferConfig(out="/tmp/x", domains=domains, **{"train_on": ("xivo", "vins"), **kw})


def test_ga_fails_above_half_iabsrel_or_under_nine_tenths_scored():
    assert _test_set("a", 1.0).failure is None
    assert "iAbsRel 0.600" in _test_set("a", 1.0, iabsrel=0.6).failure
    assert "8 of 10 frames scored" in _test_set("a", 1.0, scored=8).failure
    assert _test_set("a", 1.0, scored=9).failure is None  # 90 % exactly is enough


@pytest.mark.parametrize(
    "xivo, vins, verdict",
    [
        ((-30.0, 2.0), (-17.0, 2.0), "IS reproduced"),
        ((-8.0, 1.0), (-36.0, 1.0), "is NOT reproduced (the ordering is reversed)"),
        ((-20.0, 3.0), (-18.0, 3.0), "is NOT decided here"),
    ],
)
def test_the_ordering_compares_the_clustered_set_with_the_spread_one(xivo, vins, verdict):
    tests = [_test_set("xivo", 0.5), _test_set("vins", 1.55)]  # XIVO clustered, VINS spread
    change = {("xivo", "xivo"): xivo, ("vins", "vins"): vins, ("xivo", "vins"): (0.0, 0.0), ("vins", "xivo"): (0, 0)}
    text = _transfer().ordering_finding(_config(), tests, change)
    assert verdict in text
    assert "xivo (Clark-Evans 0.50" in text and "against vins (Clark-Evans 1.55" in text


def test_a_set_where_ga_fails_is_never_part_of_the_ordering():
    tests = [_test_set("xivo", 0.5, iabsrel=1.2), _test_set("vins", 1.55)]
    change = {("xivo", "xivo"): (-40.0, 1.0), ("vins", "vins"): (-10.0, 1.0)}
    assert "cannot be judged" in _transfer().ordering_finding(_config(), tests, change)


def test_config_checks():
    TransferConfig, Mix = _transfer().TransferConfig, _transfer().Mix
    with pytest.raises(InputError, match="share dataset and train_split"):
        TransferConfig(
            out="/tmp/x",
            domains=(_domain("a"), _domain("b", "visynth:/data/other")),
            mixes=(Mix("mix", ("a", "b")),),
        )
    with pytest.raises(InputError, match="at least two distinct domains"):
        Mix("mix", ("a",))
    with pytest.raises(InputError, match="weights must be 2 numbers > 0"):
        Mix("mix", ("a", "b"), (1.0, 0.0))
    with pytest.raises(InputError, match="seeds must be distinct"):
        _config(seeds=(0, 0))
    with pytest.raises(InputError, match="must not set seed"):
        _config(training={"seed": 3})
    with pytest.raises(InputError, match="unknown domain"):
        _config(train_on=("nope",))
    assert _config(seed=4).seeds == (4,)  # default: one training seed, the data's
    with pytest.raises(InputError, match="temporal_ga"):
        _config(temporal_ga="kalman:-1")
    assert _config(temporal_ga="window:5").temporal_ga == "window:5"
