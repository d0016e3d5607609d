"""Fuzzing the user-facing entry points (issue 14): mutated models, scans and host requests never
end in a traceback, an internal error, a changed input or a half-written --out (tests/helpers_fuzz.py).

Seeded and bounded by a count, not a clock (a time box ran fewer cases the busier the machine): the
same 10 cases on every run, every kind twice, two of them as real processes;
`scripts/fuzz_inputs.py --seconds 600` runs the same for longer and over other seeds.
"""

from helpers_fuzz import fuzz


def test_fuzzed_models_scans_and_requests_end_in_exit_0_1_or_2_with_one_line_and_inputs_unchanged(tmp_path):
    failures, n = fuzz(tmp_path, seconds=0.0, seed=20261221, processes=2, cases=10)
    assert n == 10
    assert not failures, "\n".join(failures)
