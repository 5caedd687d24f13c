"""V_stop: the binomial training targets, the metrics against V_stop, the epistemic score and the
choice of adaptive repeats, each on data whose answer is known."""

import numpy as np
import pytest

from prism_core.errors import InputError
from prism_core.learning import vstop
from prism_core.learning.losses import class_weights, outcome_targets
from prism_core.learning.sampling import Outcomes, disagreement, mutual_information, plan_repeats
from prism_core.learning.vstop import KINDS, truth_set_of


def _weighted_bce(p, target, weight):
    return float(np.sum(-weight * (target * np.log(p) + (1 - target) * np.log(1 - p))))


def test_hard_labels_give_exactly_the_papers_class_weights():
    y = np.array([True, False, True, True, False, True, True])
    target, weight = outcome_targets(y.astype(float))
    assert np.array_equal(target, y.astype(float))
    assert np.array_equal(weight, class_weights(y))


def test_k_of_n_is_the_sum_of_its_rollouts_losses():
    # three states, rolled out 1, 4 and 8 times: the aggregated loss equals the loss over every
    # rollout as its own row, class weights included, at any predictions
    n = np.array([1, 4, 8])
    k = np.array([1, 1, 6])
    rows_y = np.concatenate([[1.0] * ki + [0.0] * (ni - ki) for ki, ni in zip(k, n, strict=True)])
    rows_p = np.repeat([0.9, 0.3, 0.6], n)
    t_rows, w_rows = outcome_targets(rows_y)
    t_agg, w_agg = outcome_targets(k / n, counts=n)
    for p in ([0.9, 0.3, 0.6], [0.2, 0.5, 0.99]):
        rows_p = np.repeat(p, n)
        assert _weighted_bce(np.array(p), t_agg, w_agg) == pytest.approx(
            _weighted_bce(rows_p, t_rows, w_rows)
        )


def test_design_weights_balance_the_classes_under_p_nom():
    y = np.array([1.0, 1.0, 0.0, 0.0])
    w = np.array([3.0, 1.0, 1.0, 1.0])
    _, mass = outcome_targets(y, weights=w)
    assert mass[y == 1].sum() == pytest.approx(mass[y == 0].sum())
    assert mass[0] == pytest.approx(3 * mass[1])


def _truth(v_true, n, rng, groups=None):
    safe = rng.binomial(n, v_true)
    outcomes = [[(True, None)] * int(s) + [(False, "contact")] * int(n - s) for s in safe]
    g = groups if groups is not None else [f"t{i % 5}" for i in range(len(v_true))]
    return truth_set_of(np.zeros((len(v_true), 1)), outcomes, g, range(len(v_true)))


def test_brier_to_v_stop_is_unbiased_where_the_plain_one_is_not():
    rng = np.random.default_rng(0)
    v_true = rng.uniform(0, 1, 4000)
    ts = _truth(v_true, 8, rng)
    num, den = vstop.per_state_terms(v_true, ts, 0.5)["brier"]
    # the perfect monitor scores ~0 against V_stop ...
    assert abs(num.sum() / den.sum()) < 0.003
    # ... where against k/n it would pay the sampling noise V(1 − V)/n
    plain = np.mean((v_true - ts.v_stop) ** 2)
    assert plain == pytest.approx(np.mean(v_true * (1 - v_true)) / 8, rel=0.1)


def test_operating_point_passes_the_target_share_of_safe_rollouts():
    rng = np.random.default_rng(1)
    v_true = rng.uniform(0, 1, 500)
    ts = _truth(v_true, 8, rng)
    p = v_true + rng.normal(0, 0.05, v_true.size)
    tau = vstop.operating_point(p, ts, 0.9)
    share = ts.safe[p >= tau].sum() / ts.safe.sum()
    assert 0.9 <= share < 0.92


def test_score_calibrates_on_validation_and_ranks_the_better_monitor_first():
    rng = np.random.default_rng(2)
    v_val, v_test = rng.uniform(0, 1, 600), rng.uniform(0, 1, 600)
    val, test = _truth(v_val, 8, rng), _truth(v_test, 8, rng)

    def squash(v):  # a monotone distortion the temperature can undo
        z = np.log(v / (1 - v) + 1e-9)
        return 1 / (1 + np.exp(-3 * z + 1))

    good = vstop.score(
        squash(np.clip(v_val, 0.01, 0.99)), val, squash(np.clip(v_test, 0.01, 0.99)), test, n_boot=200
    )
    noisy = np.clip(v_test + rng.normal(0, 0.25, v_test.size), 0.01, 0.99)
    bad = vstop.score(squash(np.clip(v_val, 0.01, 0.99)), val, squash(noisy), test, n_boot=200)
    assert good.values["brier"].estimate < 0.01
    assert bad.values["brier"].estimate > good.values["brier"].estimate + 0.02
    assert good.values["auroc"].estimate > bad.values["auroc"].estimate
    lo, hi = good.values["brier"].lo, good.values["brier"].hi
    assert lo <= good.values["brier"].estimate <= hi


def test_per_kind_accuracy_counts_each_kind_apart():
    outcomes = [[(False, "contact")] * 4, [(False, "balance")] * 4, [(True, None)] * 4]
    ts = truth_set_of(np.zeros((3, 1)), outcomes, ["a", "b", "c"], [0, 1, 2])
    p = np.array([0.1, 0.9, 0.95])  # stops the contact state, lets the balance one through
    values = vstop.metric_values(p, ts, 0.5, np.array([0, 1, 2]), np.ones((1, 3)))
    assert values["unsafe_acc_contact"][0] == 1.0
    assert values["unsafe_acc_balance"][0] == 0.0
    assert values["unsafe_acc"][0] == 0.5
    assert np.isnan(values[f"unsafe_acc_{KINDS[2]}"][0])  # no "other" failures: undefined, not 0


def test_mutual_information_is_epistemic_only():
    agree_half = np.full((4, 3), 0.5)  # a coin flip everybody agrees on
    agree_sure = np.full((4, 3), 0.98)
    disagree = np.array([[0.05] * 3, [0.95] * 3, [0.05] * 3, [0.95] * 3])
    assert np.allclose(mutual_information(agree_half), 0)
    assert np.allclose(mutual_information(agree_sure), 0)
    assert np.all(mutual_information(disagree) > 0.4)
    with pytest.raises(InputError):
        mutual_information(np.full((1, 3), 0.5))


def _outcomes(index, n, safe, v):
    return Outcomes(np.array(index), np.array(n), np.array(safe), np.array(v, dtype=float))


def test_disagreement_scores_own_neighbour_and_monitor_disagreement():
    o = _outcomes([0, 2, 4, 40], [1, 1, 4, 1], [1, 0, 2, 1], [0.9, 0.1, 0.5, 0.1])
    score = disagreement(o, window=5)
    # states 0 and 2 disagree as neighbours (one point, however many neighbours); 4 has mixed
    # repeats and a disagreeing neighbour; 40 is alone but the monitor predicted the other outcome
    assert score.tolist() == [1, 1, 3, 1]


def test_repeats_go_to_disagreement_within_budget_and_never_past_the_cap():
    o = _outcomes([0, 2, 10, 30, 50], [1, 1, 1, 4, 8], [1, 0, 1, 2, 4], [0.9, 0.2, 0.95, 0.5, 0.5])
    plan = plan_repeats([o], window=4, base=1, cap=8, budget=100)[0]
    chosen = dict(plan)
    assert chosen == {0: 2, 2: 2, 30: 8}  # 10 agrees with everything; 50 is at the cap
    tight = plan_repeats([o], window=4, base=1, cap=8, budget=4)[0]
    assert dict(tight) == {30: 8}  # the mixed state first, and no partial top-ups
    consistent = _outcomes([0], [2], [2], [0.1])  # repeated before, outcomes agree: a sharp boundary
    assert plan_repeats([consistent], window=4, base=1, cap=8, budget=10) == [[]]


def test_config_names_what_is_wrong_with_repeat_and_acquisition_settings():
    from prism_core.campaign.config import CampaignConfig

    with pytest.raises(InputError, match="repeat_share > 0 needs max_repeats"):
        CampaignConfig.from_dict({"scenario": "block_brake", "repeat_share": 0.3})
    with pytest.raises(InputError, match=r"'epistemic' needs monitor\.members >= 2"):
        CampaignConfig.from_dict({"scenario": "block_brake", "acquisition": "epistemic"})
    with pytest.raises(InputError, match="val_repeats"):
        CampaignConfig.from_dict({"scenario": "block_brake", "val_repeats": 0})
    with pytest.raises(InputError, match="weighting"):
        CampaignConfig.from_dict({"scenario": "block_brake", "weighting": "magic"})
    # a campaign that repeats every state more often than max_repeats keeps its repeats
    assert CampaignConfig.from_dict({"scenario": "block_brake", "repeats": 3}).repeat_cap == 3


def test_label_bound_counts_the_truth_sets_and_the_repeat_cap():
    from prism_core.campaign.config import CampaignConfig

    base = {"scenario": "block_brake", "n0": 1, "n_i": 1, "iterations": 1, "n_val": 1, "n_test": 1}
    lengths = [100, 100, 100, 100]  # val, test, initial, one refinement trajectory
    plain = CampaignConfig.from_dict(base).label_bound(lengths)
    truth = CampaignConfig.from_dict(base | {"val_repeats": 8, "test_repeats": 8}).label_bound(lengths)
    assert truth - plain == 7 * (-(-100 // 10)) * 2  # 7 more rollouts of each validation and test state
    capped = CampaignConfig.from_dict(base | {"max_repeats": 8, "repeat_share": 0.3}).label_bound(lengths)
    assert capped > plain
