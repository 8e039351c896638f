"""The core's families: each kind the spec names is built by its family's factory, and only there is
the spec asked which kind it named."""
from __future__ import annotations

import ast
from dataclasses import replace

import numpy as np
import pytest

from companion.belief import ProbabilisticBelief, belief_for
from companion.certain_belief import BeliefMap
from companion.experience import ArrayRows
from companion.predictives import ConditionedPredictions, ConditionedPredictive, PredictionTables, predictive_for
from companion.rollouts import Model
from companion.surprise import ExactSI, GaussianSI, si_for
from companion.triggers import EvidenceTrigger, ThresholdTrigger, trigger_for
from tests.support import ROOT
from tests.support.specs import small_spec, straight_policies


def _model(spec):
    return Model.for_spec(spec, straight_policies(spec))


@pytest.mark.parametrize("kind,motion,cls,learns", [("certain", "learnt", BeliefMap, False),
                                                    ("probabilistic", "learnt", ProbabilisticBelief, True),
                                                    ("probabilistic", "fixed", ProbabilisticBelief, False)])
def test_the_belief_factory_builds_the_kind_the_spec_names(kind, motion, cls, learns):
    spec = small_spec(belief=kind)
    spec = replace(spec, belief=replace(spec.belief, motion=motion))
    belief = belief_for(spec, _model(spec))(np.zeros((0, 4)))
    assert type(belief) is cls and (belief.motion is not None) == learns
    assert not belief.out_of_date and belief.hazards.shape == (0, 4)


def test_either_belief_loads_the_model_it_is_given():
    for kind in ("certain", "probabilistic"):
        spec = small_spec(belief=kind)
        model = _model(spec)
        belief_for(spec, model)(np.array([[5.0, 5.0, 1.0, 0.0]])).load(model, np.random.default_rng(0))
        tables = model.tables if model.sampled is None else model.sampled
        assert tables.in_crater.any(), kind


def test_the_predictive_and_si_factories_build_what_the_spec_names():
    spec = small_spec()
    rows = ArrayRows({"craters": np.zeros((3, 4), int)}, np.ones((3, 4), bool))
    for predictive, cls in (("marginal", PredictionTables), ("conditioned", ConditionedPredictions)):
        for method, si in (("exact", ExactSI()), ("gaussian", GaussianSI(2.0))):
            a = replace(spec.assessment, predictive=predictive, si_method=method, gaussian_sigma_floor=2.0)
            p = predictive_for(a)(rows)
            assert type(p) is cls and p.si == si
            # only the predictive that conditions on the path is handed each step
            assert isinstance(p, ConditionedPredictive) == (predictive == "conditioned")
    with pytest.raises(ValueError):
        si_for("median")


def test_the_trigger_factory_builds_what_the_spec_names():
    a = small_spec().assessment
    assert type(trigger_for(replace(a, trigger="si"))) is ThresholdTrigger
    evidence = trigger_for(replace(a, trigger="evidence"))
    assert type(evidence) is EvidenceTrigger and evidence.floor == 1.0 / (a.rollouts + 1)
    with pytest.raises(ValueError):
        trigger_for(replace(a, trigger="never"))


FAMILY_MODULES = ("core", "belief", "certain_belief", "map_belief", "map_samples", "motion_belief", "rollouts", "goa",
                  "predictives", "surprise", "triggers")
FACTORIES = {"belief_for", "predictive_for", "si_for", "trigger_for"}
KIND_FIELDS = {"kind", "motion", "predictive", "si_method", "method", "trigger"}  # the spec fields naming a kind


def kind_switches(tree: ast.AST) -> list[int]:
    """Lines outside the factories that compare a kind field (x.kind, x.predictive, ...) with a string."""
    found = []

    def visit(node, in_factory):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            in_factory = in_factory or node.name in FACTORIES
        if isinstance(node, ast.Compare) and not in_factory:
            sides = [node.left, *node.comparators]
            if any(isinstance(s, ast.Attribute) and s.attr in KIND_FIELDS for s in sides) and \
                    any(isinstance(s, ast.Constant) and isinstance(s.value, str) for s in sides):
                found.append(node.lineno)
        for child in ast.iter_child_nodes(node):
            visit(child, in_factory)
    visit(tree, False)
    return found


@pytest.mark.parametrize("module", FAMILY_MODULES)
def test_no_kind_is_switched_on_outside_its_factory(module):
    path = ROOT / "companion" / f"{module}.py"
    assert kind_switches(ast.parse(path.read_text())) == [], path


def test_the_switch_check_can_fail():
    planted = ast.parse('def assess(self):\n    if self.settings.kind == "certain":\n        pass\n')
    assert kind_switches(planted) == [2]
