from parcel3d.core.catalog.grouping import group_key, name_stem, normalise
from parcel3d.core.assets.splits import assign, quotas

FRACTIONS = {"train": 0.7, "validation": 0.15, "test": 0.15}


def test_normalise_folds_case_accents_punctuation():
    assert normalise("Van's  Cereal!") == "vans-cereal"
    assert normalise("Dr. Grün") == normalise("DR GRUN") == "dr-grun"
    assert normalise("") == ""


def test_group_key_falls_back_to_name_stem():
    assert group_key("Polar Fizz", "Consumer Goods", "x") == "polar-fizz/consumer-goods"
    assert group_key("", "", "Pepsi_Caffeine_Free_Diet_Cola") == "pepsi/uncategorized"
    assert name_stem("Trailrunner_Shoebox_42") == "trailrunner"


def test_quota_split_follows_the_fractions_and_gives_every_split_one():
    for n in (3, 4, 6, 7, 20, 230, 1001):
        counts = quotas(n, FRACTIONS)
        assert sum(counts.values()) == n and all(c >= 1 for c in counts.values())
        for s, p in FRACTIONS.items():  # largest remainder: within one of the share (small pools: one each first)
            assert abs(counts[s] - n * p) <= (1.0 if n >= 7 else 2.0), (n, counts)
    assert quotas(2, FRACTIONS)["test"] == 0  # too few to give all three one
    assert quotas(5, {"train": 1.0, "validation": 0.0, "test": 0.0}) == {"train": 5, "validation": 0, "test": 0}


def test_assign_is_stable_and_moves_few_assets_when_one_is_added_and_seed_matters():
    keys = [f"m{i}" for i in range(500)]
    before = assign(keys, 1, "model", FRACTIONS)
    assert before == assign(list(reversed(keys)), 1, "model", FRACTIONS)  # order of the input does not matter
    after = assign(keys + ["new"], 1, "model", FRACTIONS)
    moved = sum(after[k] != v for k, v in before.items())
    assert moved <= 2, moved  # only assets next to a cut can move
    other_seed = assign(keys, 2, "model", FRACTIONS)
    assert sum(other_seed[k] != before[k] for k in keys) > 50
    kinds = assign(keys, 1, "board", FRACTIONS)
    assert sum(kinds[k] != before[k] for k in keys) > 50  # each asset kind has its own order
