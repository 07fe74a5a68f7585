"""Laws of the matrix format: grid counts, ranges, and no crash on any text."""

import math

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from schemas.expand import expand
from schemas.matrix import AxisRange, RunMatrix
from schemas.source import SourceError, load_yaml
from schemas.validation import validate_doc

finite = st.floats(-500, 500, allow_nan=False)


@given(finite, finite, st.floats(0.01, 100))
def test_axis_range_values_stay_within_and_reach_stop(start, stop, step):
    step = math.copysign(step, stop - start) if stop != start else step
    rng = AxisRange(start=start, stop=stop, step=step)
    values = rng.values()
    assert len(values) == rng.count() >= 1
    assert values[0] == start
    lo, hi = min(start, stop), max(start, stop)
    tol = 1e-9 * max(1.0, abs(stop - start) / abs(step)) * abs(step) + 1e-9
    assert all(lo - tol <= v <= hi + tol for v in values)
    # The next value would overshoot: stop is reached when it falls on a step.
    assert abs(stop - values[-1]) < abs(step) + tol


@given(
    xs=st.lists(st.floats(-50, 50), min_size=1, max_size=4),
    ys=st.lists(st.floats(-50, 50), min_size=1, max_size=4),
    alphas=st.lists(st.floats(-5, 5), min_size=1, max_size=3),
    order=st.permutations(["x_mm", "y_mm", "alpha_deg"]),
)
def test_grid_expands_to_the_product_with_the_last_axis_fastest(
    xs, ys, alphas, order, tmp_path_factory
):
    axes = {"x_mm": xs, "y_mm": ys, "alpha_deg": alphas}
    grid = ", ".join(f"{k}: [{', '.join(repr(v) for v in axes[k])}]" for k in order)
    text = f"campaign: c\nruns:\n  - {{id: A, mach: 0.8, pressure_bar: 1, theta_deg: 0, points: [{{grid: {{{grid}}}}}]}}\n"
    doc = load_yaml(text, "m.yaml")
    matrix = validate_doc(RunMatrix, doc)
    path = tmp_path_factory.mktemp("m") / "m.yaml"
    points = expand(matrix, doc, path, text).points
    assert len(points) == len(xs) * len(ys) * len(alphas)
    last = order[-1]
    assert [getattr(p, last) for p in points[: len(axes[last])]] == axes[last]
    first = order[0]
    block = len(points) // len(axes[first])
    assert [getattr(p, first) for p in points[::block]] == axes[first]


@given(st.text(max_size=300))
def test_any_text_is_either_valid_or_a_clear_problem(text):
    try:
        doc = load_yaml(text, "m.yaml")
        validate_doc(RunMatrix, doc)
    except SourceError as exc:
        assert exc.problems
        assert all(str(p).startswith("m.yaml") for p in exc.problems)


@given(
    st.recursive(
        st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=8),
        lambda children: (
            st.lists(children, max_size=4)
            | st.dictionaries(st.text(max_size=8), children, max_size=4)
        ),
        max_leaves=20,
    )
)
def test_any_yaml_structure_is_either_valid_or_a_clear_problem(data):
    text = yaml.safe_dump({"campaign": "c", "runs": data})
    with pytest.raises(SourceError) as info:
        validate_doc(RunMatrix, load_yaml(text, "m.yaml"))
    assert all(p.line >= 1 for p in info.value.problems)
