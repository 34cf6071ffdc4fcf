import math

from parcel3d.core.grouping import group_key, name_stem, normalise, split_for

FRACTIONS = {"train": 0.7, "validation": 0.15, "test": 0.15}


def test_normalise_folds_case_accents_punctuation():
    assert normalise("Van's  Cereal!") == "vans-cereal"
    assert normalise("Dr. Grün") == normalise("DR GRUN") == "dr-grun"
    assert normalise("") == ""


def test_group_key_falls_back_to_name_stem():
    assert group_key("Polar Fizz", "Consumer Goods", "x") == "polar-fizz/consumer-goods"
    assert group_key("", "", "Pepsi_Caffeine_Free_Diet_Cola") == "pepsi/uncategorized"
    assert name_stem("Trailrunner_Shoebox_42") == "trailrunner"


def test_split_fractions_match_within_binomial_tolerance():
    n = 20_000
    counts = {s: 0 for s in FRACTIONS}
    for i in range(n):
        counts[split_for(5, f"group:{i}", FRACTIONS)] += 1
    for split, p in FRACTIONS.items():
        sigma = math.sqrt(n * p * (1 - p))
        assert abs(counts[split] - n * p) < 5 * sigma, (split, counts)


def test_adding_models_never_moves_others_and_seed_matters():
    keys = [f"model:{i}" for i in range(500)]
    before = {k: split_for(1, k, FRACTIONS) for k in keys}
    after = {k: split_for(1, k, FRACTIONS) for k in keys + [f"model:new{i}" for i in range(500)]}
    assert all(after[k] == v for k, v in before.items())
    other_seed = {k: split_for(2, k, FRACTIONS) for k in keys}
    assert sum(other_seed[k] != before[k] for k in keys) > 50
