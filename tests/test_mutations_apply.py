"""The mutation list of `make mutate` (tools/mutations.toml) still applies to the current code.

Every entry's `find` text must occur exactly `count` times in its file, so a change of the code
that a mutation targets shows here at once instead of as an invalid mutant in a slow run."""
import pathlib

import pytest

from tools import mutate

ROOT = pathlib.Path(__file__).resolve().parent.parent
MUTATIONS = mutate.load()
# reported surviving before the list existed; each must stay in it
REQUIRED = {"cost-K2bar-is-K2", "V4-without-J", "omega_ud-fixed-1", "diag-switch-next-segment",
            "library-ignores-backend", "cache-key-ignores-source", "Xhat2-0-swapped",
            "tau_u-cos-sin-swapped", "tau_hat_El-swapped-in-law", "xi_El-dot-swapped",
            "observer-centre-sign", "K1-diagonal-swapped", "r_hat-printed-69b-sign"}


def test_list_is_large_and_keeps_the_reported_mutations():
    ids = {m["id"] for m in MUTATIONS}
    assert len(MUTATIONS) >= 30
    assert REQUIRED <= ids, f"missing: {sorted(REQUIRED - ids)}"
    assert {m["file"].split("/")[0] for m in MUTATIONS} == {"derive", "odin", "fmi"}


@pytest.mark.parametrize("m", MUTATIONS, ids=[m["id"] for m in MUTATIONS])
def test_mutation_applies(m):
    text = (ROOT / m["file"]).read_text()
    mutated = mutate.apply(text, m)
    assert mutated != text
    assert mutated.count(m["replace"]) >= m["count"]


def test_apply_refuses_a_wrong_count():
    m = {"id": "x", "file": "derive/x.py", "find": "a + b", "replace": "a - b", "count": 1}
    with pytest.raises(mutate.MutationError, match="contains the text 2 times, expected 1"):
        mutate.apply("a + b\na + b\n", m)
    with pytest.raises(mutate.MutationError, match="contains the text 0 times"):
        mutate.apply("c\n", m)
    assert mutate.apply("a + b\n", m) == "a - b\n"


def test_load_rejects_a_malformed_entry(tmp_path):
    bad = tmp_path / "m.toml"
    bad.write_text('[[mutation]]\nid = "a"\nfile = "README.md"\ndescription = "d"\n'
                   'find = "x"\nreplace = "y"\n')
    with pytest.raises(mutate.MutationError, match="file must be under"):
        mutate.load(bad)
    bad.write_text('[[mutation]]\nid = "a"\nfile = "odin/core.py"\ndescription = "d"\n'
                   'find = "x"\nreplace = "x"\n')
    with pytest.raises(mutate.MutationError, match="find and replace are the same"):
        mutate.load(bad)
