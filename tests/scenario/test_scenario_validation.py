"""`Scenario` rejects every malformed field with a `ScenarioError` naming it, and stays frozen."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from savmarl.errors import ScenarioError
from savmarl.scenario import Scenario, ValueOfTime, proportional_placement

N = 3
SPACES = (4, 3, 3)
FLEET = 6


def base_fields() -> dict:
    """The fields of a small valid 3-zone city: 10 spaces, 6 vehicles."""
    return dict(
        name="tiny",
        zone_ids=(10, 11, 12),
        zone_names=("North", "Centre", "South"),
        centroids_km=np.array([[0.0, 2.0], [0.0, 0.0], [0.0, -2.0]]),
        travel_time_min=np.full((24, N, N), 6.0),
        distance_km=np.full((N, N), 2.5),
        demand_per_hour=np.full((168, N, N), 0.5),
        parking_spaces=np.array(SPACES),
        parking_fee_per_hour=np.array([1.0, 2.5, 0.0]),
        fleet_size=FLEET,
        initial_vehicles=np.array([2, 2, 2]),
        value_of_time=ValueOfTime("lognormal", 15.0, 0.5),
        energy_cost_per_km=0.09,
        max_wait_min=30.0,
    )


def make(**overrides) -> Scenario:
    """A valid small scenario with some fields replaced."""
    return Scenario(**{**base_fields(), **overrides})


def entry(field: str, index: tuple[int, ...] | int, value) -> dict:
    """Overrides setting one entry of one of the base scenario's arrays."""
    array = np.array(base_fields()[field], dtype=np.float64)
    array[index] = value
    return {field: array}


def test_base_scenario_is_valid():
    scenario = make()
    assert scenario.n_zones == N
    assert scenario.fleet_size == FLEET
    assert scenario.parking_spaces.dtype == np.int64
    assert scenario.initial_vehicles.dtype == np.int64


def case(name: str, overrides: dict, field: str, fragment: str, row=None):
    """An invalid construction: the field its error must name, a fragment of its message and
    the row it must give."""
    return pytest.param(overrides, field, fragment, row, id=name)


INVALID = [
    case(
        "negative demand",
        entry("demand_per_hour", (5, 1, 2), -0.25),
        "demand_per_hour",
        "-0.25",
        (5, 1, 2),
    ),
    case(
        "nan travel time",
        entry("travel_time_min", (3, 0, 1), np.nan),
        "travel_time_min",
        "nan",
        (3, 0, 1),
    ),
    case(
        "zero travel time",
        entry("travel_time_min", (7, 2, 2), 0.0),
        "travel_time_min",
        "> 0",
        (7, 2, 2),
    ),
    case(
        "travel time 24x2x3",
        {"travel_time_min": np.ones((24, 2, 3))},
        "travel_time_min",
        "(24, 2, 3)",
    ),
    case(
        "travel time 23x3x3",
        {"travel_time_min": np.ones((23, 3, 3))},
        "travel_time_min",
        "(23, 3, 3)",
    ),
    case(
        "travel time 24x2x2",
        {"travel_time_min": np.ones((24, 2, 2))},
        "travel_time_min",
        "(24, 2, 2)",
    ),
    case("travel time 3x3", {"travel_time_min": np.ones((3, 3))}, "travel_time_min", "(3, 3)"),
    case("inf distance", entry("distance_km", (2, 0), np.inf), "distance_km", "inf", (2, 0)),
    case("zero distance", entry("distance_km", (1, 1), 0.0), "distance_km", "0.0", (1, 1)),
    case(
        "demand for 24 hours",
        {"demand_per_hour": np.ones((24, 3, 3))},
        "demand_per_hour",
        "(24, 3, 3)",
    ),
    case("non-numeric demand", {"demand_per_hour": "lots"}, "demand_per_hour", "numeric array"),
    case("negative fee", entry("parking_fee_per_hour", 1, -1.5), "parking_fee_per_hour", "-1.5", 1),
    case("fractional spaces", entry("parking_spaces", 1, 2.5), "parking_spaces", "2.5", 1),
    case("negative spaces", entry("parking_spaces", 0, -4), "parking_spaces", "-4", 0),
    case(
        "placement sums to 5 of 6",
        {"initial_vehicles": [2, 2, 1]},
        "initial_vehicles",
        "summing to 5",
    ),
    case("fractional placement", {"initial_vehicles": [2.5, 1.5, 2]}, "initial_vehicles", "2.5", 0),
    case(
        "placement above a zone's spaces",
        {"parking_spaces": [4, 1, 5]},
        "initial_vehicles",
        "parking_spaces = 1",
        1,
    ),
    # A placement that sums to the fleet and fits every zone cannot exceed the total spaces,
    # so total spaces below the fleet are reported at the first zone that overflows.
    case(
        "total spaces below the fleet",
        {"parking_spaces": [2, 2, 1]},
        "initial_vehicles",
        "got 2",
        2,
    ),
    case("duplicate zone ids", {"zone_ids": (10, 11, 10)}, "zone_ids", "got 10"),
    case("negative zone id", {"zone_ids": (10, -1, 12)}, "zone_ids", "-1", 1),
    case("bool zone id", {"zone_ids": (10, True, 12)}, "zone_ids", "True", 1),
    case("float zone id", {"zone_ids": (10, 11.0, 12)}, "zone_ids", "11.0", 1),
    case("no zones", {"zone_ids": ()}, "zone_ids", "at least one zone"),
    case("two names for three zones", {"zone_names": ("N", "S")}, "zone_names", "3 names"),
    case("names as one string", {"zone_names": "NCS"}, "zone_names", "'NCS'"),
    case("empty zone name", {"zone_names": ("N", "  ", "S")}, "zone_names", "'  '", 1),
    case("fleet of 0", {"fleet_size": 0}, "fleet_size", "got 0"),
    case("float fleet", {"fleet_size": 6.0}, "fleet_size", "6.0"),
    case("bool fleet", {"fleet_size": True}, "fleet_size", "True"),
    case("zero patience", {"max_wait_min": 0}, "max_wait_min", "> 0"),
    case("negative patience", {"max_wait_min": -5.0}, "max_wait_min", "-5.0"),
    case("nan energy cost", {"energy_cost_per_km": np.nan}, "energy_cost_per_km", "nan"),
    case("negative energy cost", {"energy_cost_per_km": -0.1}, "energy_cost_per_km", "-0.1"),
    case("string energy cost", {"energy_cost_per_km": "0.09"}, "energy_cost_per_km", "'0.09'"),
    case("vot not a ValueOfTime", {"value_of_time": 15.0}, "value_of_time", "15.0"),
    case("centroids 3x3", {"centroids_km": np.zeros((3, 3))}, "centroids_km", "(3, 3)"),
    case("centroids 2x2", {"centroids_km": np.zeros((2, 2))}, "centroids_km", "(2, 2)"),
    case("nan centroid", entry("centroids_km", (2, 1), np.nan), "centroids_km", "nan", (2, 1)),
    case("empty name", {"name": ""}, "name", "''"),
    case("blank name", {"name": "   "}, "name", "'   '"),
    case("description not a string", {"description": 3}, "description", "3"),
]


@pytest.mark.parametrize(("overrides", "field", "fragment", "row"), INVALID)
def test_invalid_field_raises_scenario_error_naming_it(overrides, field, fragment, row):
    with pytest.raises(ScenarioError) as info:
        make(**overrides)
    err = info.value
    assert err.field == field
    assert err.row == row
    message = str(err)
    assert f"field '{field}'" in message
    assert fragment in message
    if row is not None:
        assert f"at row {row}" in message


@pytest.mark.parametrize(
    ("distribution", "median", "sigma", "field", "fragment"),
    [
        ("normal", 15.0, 0.5, "value_of_time.distribution", "'normal'"),
        ("fixed", 15.0, 0.5, "value_of_time.sigma", "0.5"),
        ("lognormal", 0.0, 0.5, "value_of_time.median", "0.0"),
        ("lognormal", 15.0, -0.5, "value_of_time.sigma", "-0.5"),
        ("lognormal", np.inf, 0.5, "value_of_time.median", "inf"),
        ("lognormal", "15", 0.5, "value_of_time.median", "'15'"),
    ],
)
def test_invalid_value_of_time_raises_scenario_error_naming_it(
    distribution, median, sigma, field, fragment
):
    with pytest.raises(ScenarioError) as info:
        ValueOfTime(distribution, median, sigma)
    assert info.value.field == field
    assert fragment in str(info.value)


def test_negative_centroids_are_allowed():
    scenario = make(centroids_km=np.array([[-3.0, -1.0], [0.0, 0.0], [2.0, -7.5]]))
    assert scenario.centroids_km.min() == -7.5


# ---------------------------------------------------------------- frozen, read-only, copied
def test_fields_cannot_be_assigned():
    scenario = make()
    with pytest.raises(dataclasses.FrozenInstanceError):
        scenario.fleet_size = 3  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        scenario.value_of_time.median = 1.0  # type: ignore[misc]


ARRAY_FIELDS = [f.name for f in dataclasses.fields(Scenario) if f.type == "np.ndarray"]


def test_every_array_field_is_listed():
    assert len(ARRAY_FIELDS) == 7


@pytest.mark.parametrize("name", ARRAY_FIELDS)
def test_arrays_are_read_only_copies(name):
    source = np.array(base_fields()[name])
    scenario = make(**{name: source})
    array = getattr(scenario, name)
    before = array.copy()
    with pytest.raises(ValueError, match="read-only"):
        array.flat[0] = 1
    source.flat[0] = 1  # the caller's array is not the scenario's
    assert np.array_equal(array, before)


# ---------------------------------------------------------------- equality and replace
def test_equality_is_by_value():
    assert make() == make()
    assert make(parking_spaces=[4, 3, 3]) == make()  # lists and arrays alike
    assert make() != make(**entry("demand_per_hour", (100, 2, 0), 0.75))
    assert make() != make(max_wait_min=31.0)
    assert make() != make(value_of_time=ValueOfTime("fixed", 15.0, 0.0))
    assert make() != "tiny"
    with pytest.raises(TypeError):
        hash(make())


def test_replace_changes_one_field_and_keeps_the_original():
    scenario = make()
    changed = scenario.replace(max_wait_min=10, energy_cost_per_km=0.2)
    assert changed.max_wait_min == 10.0 and changed.energy_cost_per_km == 0.2
    assert scenario.max_wait_min == 30.0
    assert changed.replace(max_wait_min=30, energy_cost_per_km=0.09) == scenario


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"fleet_size": 7}, "initial_vehicles"),  # placement no longer sums to the fleet
        ({"max_wait_min": -1.0}, "max_wait_min"),
        ({"parking_spaces": np.array([1, 3, 3])}, "initial_vehicles"),
        ({"travel_time_min": np.ones((24, 4, 4))}, "travel_time_min"),
    ],
)
def test_replace_revalidates(changes, field):
    with pytest.raises(ScenarioError) as info:
        make().replace(**changes)
    assert info.value.field == field


# ---------------------------------------------------------------- fleets and placements
@given(st.integers(1, sum(SPACES)))
def test_with_fleet_places_the_fleet_within_spaces(fleet):
    scenario = make().with_fleet(fleet)
    assert scenario.fleet_size == fleet
    assert scenario.initial_vehicles.sum() == fleet
    assert np.all(scenario.initial_vehicles <= scenario.parking_spaces)
    assert scenario.replace(fleet_size=FLEET, initial_vehicles=[2, 2, 2]) == make()


@pytest.mark.parametrize("fleet", [0, -1, sum(SPACES) + 1, 5.0, True])
def test_with_fleet_rejects_impossible_fleets(fleet):
    with pytest.raises(ScenarioError) as info:
        make().with_fleet(fleet)
    assert info.value.field == "fleet_size"
    assert repr(fleet) in str(info.value)


@st.composite
def placement_problems(draw):
    n = draw(st.integers(1, 8))
    capacity = np.array(draw(st.lists(st.integers(0, 12), min_size=n, max_size=n)))
    weight = st.one_of(st.just(0.0), st.floats(0.0, 100.0), st.floats(1e-6, 1e-3))
    weights = np.array(draw(st.lists(weight, min_size=n, max_size=n)))
    total = draw(st.integers(0, int(capacity.sum())))
    return total, weights, capacity


@settings(max_examples=300)
@given(placement_problems())
def test_proportional_placement_is_exact_and_within_capacity(problem):
    total, weights, capacity = problem
    placement = proportional_placement(total, weights, capacity)
    assert placement.dtype.kind == "i"
    assert placement.sum() == total
    assert np.all(placement >= 0)
    assert np.all(placement <= capacity)
    assert np.all(placement[capacity == 0] == 0)


@given(placement_problems())
def test_proportional_placement_follows_weights_when_capacity_is_ample(problem):
    total, weights, _ = problem
    if weights.sum() == 0:
        weights = weights + 1.0
    capacity = np.full(len(weights), total)
    placement = proportional_placement(total, weights, capacity)
    ideal = total * weights / weights.sum()
    assert np.all(np.abs(placement - ideal) < 1 + 1e-9)
    assert np.all(placement[weights == 0] == 0)


def test_proportional_placement_known_answer():
    # Zone 0 would get 6 of 9 but holds 2; the other 7 split 1:2 with largest remainders.
    placement = proportional_placement(9, np.array([4.0, 1.0, 1.0]), np.array([2, 10, 10]))
    assert placement.tolist() == [2, 4, 3]  # ties to the lower zone index
    # No weight on open zones: spread evenly.
    placement = proportional_placement(4, np.array([5.0, 0.0, 0.0]), np.array([0, 3, 3]))
    assert placement.tolist() == [0, 2, 2]


@given(placement_problems(), st.integers(1, 5))
def test_proportional_placement_above_capacity_raises(problem, excess):
    _, weights, capacity = problem
    total = int(capacity.sum()) + excess
    with pytest.raises(ScenarioError) as info:
        proportional_placement(total, weights, capacity)
    assert info.value.field == "fleet_size"
    assert str(total) in str(info.value)


# ---------------------------------------------------------------- inputs that once escaped
@pytest.mark.parametrize("names", [None, 5])
def test_non_iterable_zone_names_raise_scenario_error(names):
    with pytest.raises(ScenarioError) as info:
        make(zone_names=names)
    assert info.value.field == "zone_names"


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_parking_spaces_beyond_int64_are_rejected_as_parking_spaces():
    with pytest.raises(ScenarioError) as info:
        make(parking_spaces=[1e20, 3, 3])
    assert info.value.field == "parking_spaces"


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize(
    ("total", "weights"),
    [(3, [-1.0, 2.0]), (3, [np.nan, 2.0]), (3, [np.inf, 1.0]), (-2, [1.0, 1.0])],
)
def test_proportional_placement_is_valid_or_raises(total, weights):
    try:
        placement = proportional_placement(total, np.array(weights), np.array([5, 5]))
    except ScenarioError:
        return
    assert placement.sum() == total and np.all(placement >= 0)
