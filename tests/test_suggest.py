"""The "did you mean" of error messages: the nearest valid name, and the list of them."""

from __future__ import annotations

import pytest

from cdci_gen.suggest import closest, valid_names

STATES = ("x", "y", "psi", "u", "v", "omega")


@pytest.mark.parametrize(
    ("typed", "meant"),
    [("omga", "omega"), ("omegaa", "omega"), ("ps", "psi"), ("speed", None), ("q", None)],
)
def test_the_closest_name_is_suggested_only_when_it_is_close(typed, meant):
    assert closest(typed, STATES) == meant


def test_case_counts_for_little():
    assert closest("tau_R", ("tau_u", "tau_r")) == "tau_r"
    assert closest("PSI", STATES) == "psi"


def test_the_message_suggests_and_lists_in_the_given_order():
    assert valid_names("omga", STATES, "states") == (
        "did you mean 'omega'? states: x, y, psi, u, v, omega"
    )


def test_without_a_close_name_only_the_list_is_given():
    assert valid_names("speed", STATES, "states") == "states: x, y, psi, u, v, omega"


def test_an_empty_set_of_names_says_so():
    assert valid_names("a", (), "inputs") == "the model has no inputs"
