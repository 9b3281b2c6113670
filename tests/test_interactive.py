"""Interactive figure specifications: traces from a figure's data, units on hover, safe JSON."""

import json
import math

import pandas as pd

from torsionkit.reports.interactive import script_json, spec


def test_one_trace_per_group_with_the_data_and_units_on_hover():
    data = pd.DataFrame(
        {
            "variant": ["a", "a", "b", "b"],
            "rpm": [1000.0, 2000.0, 1000.0, 2000.0],
            "amplitude_rpm": [1.0, math.nan, 3.0, 4.0],
        }
    )
    made = spec(data, "rpm", "amplitude_rpm", "variant", "engine speed [rpm]", "speed [rpm]")
    assert [t["name"] for t in made["data"]] == ["a", "b"]
    assert made["data"][0]["x"] == [1000.0, 2000.0]
    assert made["data"][0]["y"] == [1.0, None]  # a gap, not NaN (not JSON)
    hover = made["data"][0]["hovertemplate"]
    assert "engine speed %{x:.4g} rpm" in hover
    assert "speed %{y:.4g} rpm" in hover
    assert made["layout"]["xaxis"]["title"]["text"] == "engine speed [rpm]"


def test_the_json_cannot_end_its_script_element():
    nasty = "</script><script>window.alerted = 1</script><!--"
    data = pd.DataFrame({"variant": [nasty], "t": [0.0], "y": [1.0]})
    made = spec(data, "t", "y", "variant", "time [s]", "speed [rpm]")
    text = script_json(made)
    assert "<" not in text
    assert ">" not in text
    assert json.loads(text) == made
    assert json.loads(text)["data"][0]["name"] == nasty
