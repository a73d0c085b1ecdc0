"""dcomm.validate: the one-line checks of config values, their accepted values and wording."""

import math
import subprocess
import sys

import pytest

from dcomm.validate import integer, integers, number, one_of, probability


def _message(check, *args, **kwargs) -> str:
    with pytest.raises(ValueError) as exc:
        check(*args, **kwargs)
    return str(exc.value)


def test_integer_accepts_ints_in_range():
    assert integer("k", 0) == 0 and integer("k", 7, 2) == 7
    assert integer("k", 255, 0, 255) == 255 and integer("k", 0, 0, 255) == 0
    assert integer("k", None, 0, null=True) is None


@pytest.mark.parametrize("args, kwargs, message", [
    (("env.size", 1, 2), {}, "env.size must be an integer >= 2, got 1"),
    (("k", -1), {}, "k must be an integer >= 0, got -1"),
    (("k", True, 0), {}, "k must be an integer >= 0, got True"),
    (("k", False, 0), {}, "k must be an integer >= 0, got False"),
    (("k", 4.0, 2), {}, "k must be an integer >= 2, got 4.0"),
    (("k", "3", 0), {}, "k must be an integer >= 0, got '3'"),
    (("k", None, 0), {}, "k must be an integer >= 0, got None"),
    (("k", 256, 0, 255), {}, "k must be an integer in 0..255, got 256"),
    (("k", -1, 0, 255), {}, "k must be an integer in 0..255, got -1"),
    (("k", -1, 0), {"null": True}, "k must be null or an integer >= 0, got -1"),
    (("k", True, 0), {"null": True}, "k must be null or an integer >= 0, got True"),
])
def test_integer_refuses(args, kwargs, message):
    assert _message(integer, *args, **kwargs) == message


def test_integers_accepts_lists_of_ints_in_range_or_named_values():
    assert integers("k", [10, 10], 1, length=2) == [10, 10] and integers("k", (3, -1), 1, also=(-1,)) == [3, -1]
    assert integers("k", []) == []


@pytest.mark.parametrize("args, kwargs, message", [
    (("train.fanout", [10], 1), {"length": 2, "also": (-1,)},
     "train.fanout must be a list of 2 integers, each >= 1 or -1, got [10]"),
    (("k", [1, 0], 1), {}, "k must be a list of integers, each >= 1, got [1, 0]"),
    (("k", [1, True]), {}, "k must be a list of integers, each >= 0, got [1, True]"),
    (("k", 5), {}, "k must be a list of integers, each >= 0, got 5"),
])
def test_integers_refuses(args, kwargs, message):
    assert _message(integers, *args, **kwargs) == message


def test_number_accepts_finite_ints_and_floats_within_bounds():
    assert number("k", -3.5) == -3.5
    assert number("k", 2) == 2.0 and isinstance(number("k", 2), float)
    assert number("k", 0.0, 0) == 0.0 and number("k", 1e-9, 0, low_open=True) == 1e-9
    assert number("k", 0.0, 0, 1, high_open=True) == 0.0 and number("k", 1, 0, 1) == 1.0
    assert number("k", -1.0, high=0) == -1.0


@pytest.mark.parametrize("args, kwargs, message", [
    (("k", math.nan), {}, "k must be a finite float, got nan"),
    (("k", math.inf), {}, "k must be a finite float, got inf"),
    (("k", True), {}, "k must be a finite float, got True"),
    (("k", "1.0"), {}, "k must be a finite float, got '1.0'"),
    (("k", None), {}, "k must be a finite float, got None"),
    (("env.w_stay", -0.5, 0), {}, "env.w_stay must be a finite float >= 0, got -0.5"),
    (("k", math.nan, 0), {}, "k must be a finite float >= 0, got nan"),
    (("k", math.inf, 0), {}, "k must be a finite float >= 0, got inf"),
    (("k", False, 0), {}, "k must be a finite float >= 0, got False"),
    (("k", 0.0, 0), {"low_open": True}, "k must be a finite float > 0, got 0.0"),
    (("k", 0.5, 1), {}, "k must be a finite float >= 1, got 0.5"),
    (("k", 1.0, None, 1), {"high_open": True}, "k must be a finite float < 1, got 1.0"),
    (("k", 2, None, 1), {}, "k must be a finite float <= 1, got 2"),
    (("k", 1.0, 0, 1), {"high_open": True}, "k must lie in [0, 1), got 1.0"),
    (("k", 0.0, 0, 1), {"low_open": True}, "k must lie in (0, 1], got 0.0"),
    (("k", 0.0, 0, 1), {"low_open": True, "high_open": True}, "k must lie in (0, 1), got 0.0"),
    (("k", math.nan, 0, 1), {}, "k must lie in [0, 1], got nan"),
    (("k", 3.0, 0.5, 2.5), {}, "k must lie in [0.5, 2.5], got 3.0"),
])
def test_number_refuses(args, kwargs, message):
    assert _message(number, *args, **kwargs) == message


def test_probability():
    assert probability("k", 0) == 0.0 and probability("k", 1) == 1.0 and probability("k", 0.25) == 0.25
    for bad in (-0.1, 1.5, math.nan, math.inf, True, "0.5"):
        assert _message(probability, "faults.flip", bad) == f"faults.flip must lie in [0, 1], got {bad!r}"


def test_one_of():
    assert one_of("k", "a", ("a", "b")) == "a" and one_of("k", None, ["a"], null=True) is None
    assert _message(one_of, "train.algo", "sgd", ("a2c", "ppo")) == "train.algo must be one of a2c, ppo; got 'sgd'"
    assert _message(one_of, "k", None, ("a", "b")) == "k must be one of a, b; got None"
    assert _message(one_of, "model.topology", "ring", ("pairs", "all"), null=True) \
        == "model.topology must be null or one of pairs, all; got 'ring'"
    assert _message(one_of, "k", "x", {"a": 1, "b": 2}) == "k must be one of a, b; got 'x'"  # a mapping's keys


def test_imports_nothing_heavy():
    code = "import sys, dcomm.validate; print(sorted(m for m in ('torch', 'numpy', 'omegaconf') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
