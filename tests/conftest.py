"""Test-suite settings.

Hypothesis runs derandomized in ``make test`` (profile ``ci``), so that a clean
clone's suite is reproducible; ``make fuzz`` runs the same property tests with
fresh random examples (profile ``explore``) and, through
``IMPACTGEN_HYPOTHESIS_SCALE`` (tests/examples.py), ten times as many, where a new
counterexample is a finding to fix, not a flaky CI run.
"""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("IMPACTGEN_HYPOTHESIS_PROFILE", "ci"))


_OWN_CACHE: list[str] = []

#: The compiled models of the test runs: kept between runs (a second ``make test-fast`` reuses
#: every library whose model and generator are unchanged: the key is the model's hash and the
#: generator's fingerprint, impactgen.runtime.cache), under build/, which git ignores and
#: ``make clean`` removes.  ``IMPACTGEN_TEST_CACHE=fresh`` gives a run its own empty cache instead,
#: removed at its end (what a fresh clone sees).
TEST_CACHE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "build", "test-cache")
#: Entries of TEST_CACHE not written for this long are removed at the start of a run (seconds).
TEST_CACHE_KEEP = 7 * 24 * 3600.0


def pytest_configure(config: object) -> None:
    """Compiled models (impactgen.runtime.compiled) are cached in one directory for the run, chosen
    by the controlling process and inherited by the xdist workers, so test modules and workers share
    them; never the user's ~/.cache.  TEST_CACHE by default, kept between runs; a temporary
    directory removed at the end with ``IMPACTGEN_TEST_CACHE=fresh``."""
    import tempfile

    if "PYTEST_XDIST_WORKER" in os.environ:
        return  # inherits the controller's IMPACTGEN_CACHE
    if os.environ.get("IMPACTGEN_TEST_CACHE") == "fresh":
        _OWN_CACHE.append(tempfile.mkdtemp(prefix="impactgen-test-cache-"))
        os.environ["IMPACTGEN_CACHE"] = _OWN_CACHE[0]
        return
    os.makedirs(TEST_CACHE, exist_ok=True)
    _prune(TEST_CACHE)
    os.environ["IMPACTGEN_CACHE"] = TEST_CACHE


def _prune(root: str) -> None:
    """Remove the entries of the test cache written more than TEST_CACHE_KEEP ago (by their mtime;
    each entry is a directory that impactgen.runtime.compiled wrote, and its lock files go with it).
    An entry still in use is then built again once."""
    import shutil
    import time

    now = time.time()
    for entry in os.scandir(root):
        try:
            if now - entry.stat().st_mtime > TEST_CACHE_KEEP:
                if entry.is_dir():
                    shutil.rmtree(entry.path)
                else:
                    os.unlink(entry.path)
        except OSError:
            continue


def pytest_unconfigure(config: object) -> None:
    import shutil

    for d in _OWN_CACHE:
        shutil.rmtree(d, ignore_errors=True)


#: Tests marked slow by their measured time (issue 31): every test whose own run (the call, not
#: its module's fixtures) took at least 3 s in ``make test-fast`` on this project's 2-core machine
#: (pytest --durations), with the seconds measured.  A node id or its prefix (a parametrised case).
#: ``make test`` runs them; ``make test-fast`` does not.  An entry that matches no collected test of
#: its test function fails the collection, so that the table stays true.
SLOW_CASES: tuple[tuple[str, float], ...] = (
    ("tests/verify/test_fig56.py::test_coarse_search_through_cli", 12.0),
    ("tests/verify/test_fig56.py::test_basin_rows_are_recorded_for_both_geometries", 6.2),
    ("tests/derive/test_surface_models.py::test_generated_foot_point_against_a_distance_minimisation", 6.6),
    ("tests/runtime/test_rk_impact.py::test_impact_map_and_jacobians_against_scipy_finite_differences[chain5_wall]", 12.1),
    ("tests/runtime/test_rk_flight.py::test_flight_agrees_with_scipy_events[chain5_wall]", 10.8),
    ("tests/verify/test_agreement_numerical.py::test_a_perturbed_c_flight_and_casadi_flow_fail_their_rows", 10.1),
    ("tests/derive/test_bounded_cost.py::test_specific_answers", 8.7),
    ("tests/cli/test_cli.py::test_stability_command", 8.6),
    ("tests/derive/test_guard_degrees.py::test_root_isolation_matches_mpmath_roots", 7.8),
    ("tests/derive/test_flight.py::test_disk_flights_match_ode_with_event_location[disk_on_parabola_vertical]", 7.7),
    ("tests/derive/test_flight.py::test_disk_flights_match_ode_with_event_location[bouncing_disk]", 7.4),
    ("tests/verify/test_reproduce.py::test_dask_local_cluster_gives_identical_table", 7.3),
    ("tests/derive/test_stability_user_models.py::test_double_pendulum_against_a_wall", 6.9),
    ("tests/runtime/test_rk_impact.py::test_impact_map_and_jacobians_against_scipy_finite_differences[chain3_wall]", 6.9),
    ("tests/cli/test_show.py::test_large_model_full_output_is_complete", 6.2),
    ("tests/runtime/test_runtime_solve.py::test_runtime_reset_against_the_raw_impulse_equations[chain5]", 5.7),
    ("tests/derive/test_stability_user_models.py::test_falling_rod_sequence_free", 5.6),
    ("tests/verify/test_agreement_numerical.py::test_a_perturbed_impact_map_fails_its_rows", 5.5),
    ("tests/derive/test_newton_laws.py::test_verify_agreement_passes_for_newton_guards[rough-rod]", 5.4),
    ("tests/derive/test_stability_user_models.py::test_triple_pendulum_against_a_wall", 4.9),
    ("tests/runtime/test_casadi_flow.py::test_flow_against_scipy[pendulum_4]", 4.9),
    ("tests/derive/test_time.py::test_the_first_period_doubling", 4.9),
    ("tests/project/test_docs.py::test_python_blocks_run", 4.8),
    ("tests/project/test_examples.py::test_python_example", 4.8),
    ("tests/verify/test_paper_figures.py::test_committed_figures_are_drawn_from_the_committed_tables", 4.7),
    ("tests/cli/test_cli.py::test_stability_inputs[args1-", 4.6),
    ("tests/derive/test_impact.py::test_property_random_spd_linear_guards", 4.6),
    ("tests/derive/test_control.py::test_cli_controller_report", 4.6),
    ("tests/runtime/test_output_dirs.py::test_killed_at_every_system_call_the_directory_is_always_complete[two-renames]", 4.5),
    ("tests/runtime/test_runtime_solve.py::test_simultaneous_runtime_law_against_the_stacked_raw_system", 4.4),
    ("tests/verify/test_agreement_numerical.py::test_a_model_with_a_control", 4.4),
    ("tests/verify/test_verify_user_model.py::test_user_model_verify", 4.4),
    ("tests/verify/test_reproduce.py::test_killed_then_resumed", 4.3),
    ("tests/runtime/test_runtime_solve.py::test_impact_map_jacobians_through_the_runtime_solve", 4.3),
    ("tests/derive/test_stability_user_models.py::test_double_pendulum_endings", 4.3),
    ("tests/cli/test_cli.py::test_stability_uncontrolled_orbits", 4.2),
    ("tests/derive/test_forces.py::test_actuator_inputs_on_a_dense_chain", 4.2),
    ("tests/derive/test_rk_stability.py::test_full_section_step_compiled_against_python", 4.2),
    ("tests/derive/test_tolerances.py::test_numerical_flight_statuses_agree", 4.1),
    ("tests/runtime/test_runtime_solve.py::test_large_dense_resets_use_a_runtime_solve", 4.0),
    ("tests/runtime/test_output_dirs.py::test_killed_at_every_system_call_the_directory_is_always_complete[exchange]", 4.0),
    ("tests/runtime/test_codegen.py::test_sanitizer_clean_on_hostile_inputs[rimless_wheel]", 4.0),
    ("tests/derive/test_stability_user_models.py::test_full_section_reproduces_the_reduced_one", 3.9),
    ("tests/verify/test_reproduce.py::test_committed_reproduction_is_current", 3.8),
    ("tests/runtime/test_casadi_flow.py::test_flow_against_scipy[chain3_wall]", 3.8),
    ("tests/derive/test_time.py::test_the_printed_closed_forms", 3.7),
    ("tests/verify/test_walkers.py::test_the_compiled_flight_passes_over_a_scuff", 3.7),
    ("tests/runtime/test_rk_flight.py::test_a_guard_crossed_within_one_step_is_found[0.02]", 3.6),
    ("tests/derive/test_bounded_cost.py::test_builtin_laws_do_not_depend_on_the_candidate_time_limit", 3.5),
    ("tests/derive/test_guard_degrees.py::test_curved_guard_flights[ellipse_billiard]", 3.5),
    ("tests/analysis/test_simulate.py::test_impact_times_against_scipy[wedge_billiard]", 3.4),
    ("tests/runtime/test_compiled_api.py::test_corpus_compiled_runs_match_python[box_ball-floor-1]", 3.4),
    ("tests/project/test_examples.py::test_notebook_runs", 3.4),
    ("tests/derive/test_newton_laws.py::test_verify_reference_discriminates_the_law[rough-rod]", 3.4),
    ("tests/runtime/test_runtime_solve.py::test_c_and_casadi_resets_with_a_runtime_solve", 3.3),
    ("tests/runtime/test_compiled_api.py::test_a_busy_cache_entry_is_waited_for", 3.1),
    ("tests/derive/test_guard_degrees.py::test_wall_flights_agree_with_event_location", 3.1),
    ("tests/derive/test_control.py::test_cli_controller_file_and_gains", 3.1),
    ("tests/derive/test_stability_user_models.py::test_full_section_inputs", 3.1),
    ("tests/derive/test_control.py::test_energy_law_15_reproduces_the_exact_billiard_interval", 3.0),
    ("tests/derive/test_newton_laws.py::test_verify_agreement_passes_for_newton_guards[rough-disk]", 3.0),
    ("tests/runtime/test_codegen.py::test_sanitizer_clean_on_hostile_inputs[wedge_billiard]", 3.0),
)


#: The slowest modules (their setups take minutes: the corpus's CLI runs, the papers' claims),
#: scheduled first.  pytest-xdist's ``--dist loadfile`` hands whole modules to the workers in
#: collection order, so a slow module collected last (test_verify.py) kept one worker busy while
#: the other sat idle; with these first, the short modules fill in around them.
SLOW_FIRST = (
    "test_corpus.py",
    "test_verify.py",
    "test_verify_agreement.py",
    "test_fuzz.py",
    "test_rk_impact.py",
    "test_parameters_hypothesis.py",
    "test_rk_flight.py",
)


@pytest.hookimpl(tryfirst=True)  # before -m deselects: a test marked here is then deselected by -m "not slow"
def pytest_collection_modifyitems(session: object, config: object, items: list) -> None:
    functions = {item.nodeid.split("[", 1)[0] for item in items}
    for prefix, _seconds in SLOW_CASES:
        matched = [item for item in items if item.nodeid.startswith(prefix)]
        if not matched and prefix.split("[", 1)[0] in functions:
            raise pytest.UsageError(f"tests/conftest.py SLOW_CASES: {prefix!r} matches no test")
        for item in matched:
            item.add_marker(pytest.mark.slow)

    def rank(item: object) -> int:
        name = os.path.basename(str(getattr(item, "fspath", "")))
        return SLOW_FIRST.index(name) if name in SLOW_FIRST else len(SLOW_FIRST)

    items.sort(key=rank)  # stable: each module keeps its own order
