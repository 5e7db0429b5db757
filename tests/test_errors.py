"""cosim/errors.py: the "did you mean" every unknown-name error ends with."""
from cosim.errors import close_matches


def test_a_truncated_name_offers_the_names_it_begins_first():
    names = ["x.vs", "x.Fs", "x.position", "x.position_start", "y.position"]
    assert close_matches("x.pos", names) == "; did you mean x.position, x.position_start, x.vs?"


def test_case_does_not_hide_a_match_and_repeats_are_offered_once():
    assert close_matches("x.t_l", ["x.T_L", "y.T_L", "x.T_L"]) == "; did you mean x.T_L, y.T_L?"


def test_nothing_close_and_an_empty_name_offer_nothing():
    assert close_matches("ctrl", ["stage", "controller_x", "controller_y"]) == ""
    assert close_matches("", ["a", "b"]) == ""
