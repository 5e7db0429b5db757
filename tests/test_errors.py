"""cosim/errors.py: the "did you mean" every unknown-name error ends with."""
from conftest import SCENARIOS

from cosim.errors import close_matches


def test_a_truncated_name_offers_the_names_it_begins_first():
    names = ["x.vs", "x.Fs", "x.position", "x.position_start", "y.position"]
    assert close_matches("x.pos", names) == "; did you mean x.position, x.position_start, x.vs?"


def test_case_does_not_hide_a_match_and_repeats_are_offered_once():
    assert close_matches("x.t_l", ["x.T_L", "y.T_L", "x.T_L"]) == "; did you mean x.T_L, y.T_L?"


def test_nothing_close_and_an_empty_name_offer_nothing():
    assert close_matches("ctrl", ["stage", "controller_x", "controller_y"]) == ""
    assert close_matches("", ["a", "b"]) == ""


def test_an_error_in_a_result_pickles_even_where_dask_pickles_exception_chains(tmp_path):
    """Dask's tblib, once imported, pickles every existing exception class with its chain; an FmuError raised while
    lxml's parse error was handled then failed to pickle (its error log does not), and a worker's result with it.
    A result's error is held detached, so it travels; its message, kind and exit code with it."""
    import subprocess
    import sys
    import textwrap

    script = textwrap.dedent("""
        import pickle
        from cosim.errors import FmuError
        from cosim.runs.run_result import RunResult
        from cosim.scenario.scenario_loader import load_scenario
        import distributed                       # tblib's reducers for every exception class that exists now
        from lxml import etree

        try:
            try:
                etree.fromstring(b"<a><b></a>")
            except Exception as exc:
                raise FmuError(f"bad.fmu: not a valid FMU: {exc}") from None
        except FmuError as raised:
            error = raised
        try:
            pickle.dumps(error)
            print("the chain pickled")          # the premise failed: tblib did not take the class
        except TypeError:
            pass
        result = RunResult(load_scenario(%r), "partial", str(error), error=error)
        back = pickle.loads(pickle.dumps(result))
        print(type(back.error).__name__, back.error.exit_code, back.error.__context__, str(back.error)[:26])
    """ % str(SCENARIOS / "paper_circle.yaml"))
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.stdout.strip() == "FmuError 2 None bad.fmu: not a valid FMU:", done.stdout + done.stderr
