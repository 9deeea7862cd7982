"""omniloc.geometry.numeric: the compiled selection and median against numpy."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from omniloc.geometry.numeric import median, median_inplace, select

_values = st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=40)


@settings(max_examples=40, deadline=None)
@given(_values, st.data())
def test_select_is_the_kth_order_statistic_and_partitions(values, data):
    a = np.array(values)
    k = data.draw(st.integers(0, len(values) - 1))
    e = np.concatenate([a, [np.inf]])  # a value past n that must stay where it is
    got = select(e, len(values), k)
    assert got == np.sort(a)[k]
    assert np.all(e[:k] <= got) and np.all(e[k + 1:len(values)] >= got) and e[-1] == np.inf
    assert sorted(e[:len(values)]) == sorted(a)


@settings(max_examples=40, deadline=None)
@given(_values)
def test_median_is_numpys_and_leaves_its_input(values):
    a = np.array(values)
    before = a.copy()
    assert median(a, len(a)) == np.median(a)
    assert np.array_equal(a, before)
    assert median_inplace(a.copy(), len(a)) == np.median(a)
    assert median(np.concatenate([a, [1e9, -1e9]]), len(a)) == np.median(a)  # only a[:n] counts


def test_median_of_nothing_is_nan():
    assert np.isnan(median(np.zeros(3), 0))
