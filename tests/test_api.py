"""The notebook door: one lazy import, units at the door, results that show themselves."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pint
import pytest

import torsionkit as tk
from torsionkit.errors import ConfigurationError, UnitError
from torsionkit.toolkit.components import Shaft
from torsionkit.toolkit.units import si_values, to_si

RPM = math.pi / 30


def test_importing_the_package_loads_no_numerics():
    code = (
        "import sys, json, torsionkit as tk; "
        "print(json.dumps([m for m in ('numpy', 'pint', 'numba', 'pandas') if m in sys.modules]))"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(run.stdout) == []


@pytest.mark.parametrize("name", sorted(tk._API))
def test_every_name_of_the_namespace_is_a_function_not_a_module(name):
    value = getattr(tk, name)
    assert callable(value)
    assert not isinstance(value, type(sys))  # no module in place of a function
    assert name in dir(tk)


def test_no_module_of_the_package_shadows_a_function_of_the_namespace():
    # ``from torsionkit.linear import campbell`` must not give a module where ``tk.campbell``
    # is a function: no module file anywhere in the package carries a namespace function's name
    # (the command line's modules are its verbs, never imported for their functions)
    package = Path(tk.__file__).parent
    modules = {
        path.stem for path in package.rglob("*.py") if "cli" not in path.relative_to(package).parts
    }
    functions = {name for name in tk._API if not name[0].isupper()}
    assert modules & functions == set()


def test_the_generic_harmonic_balance_is_at_the_door():
    # the generic harmonic balance's names are the modules' own objects (not copies), and a
    # problem posed through them solves: a linear oscillator (a zero law, ζ = 0.05, F = 0.1)
    # at Ω = 0.5 against the closed form |X| = F/√((1 − Ω²)² + (2ζΩ)²), to 1e-9 relative
    # (the Newton tolerance on a linear residual)
    from torsionkit.nonlinear.harmonic import solve, stability

    assert tk.HarmonicProblem is solve.HarmonicProblem
    assert tk.hill_stability is stability.hill_stability

    def law(x, v):
        return np.zeros_like(x), np.zeros_like(x), np.zeros_like(v)

    def forcing(p, b):
        f = np.zeros((1, b.size))
        f[0, 1] = 0.1
        return f, np.zeros_like(f)

    zeta = 0.05
    problem = tk.HarmonicProblem(
        1,
        tk.second_order([[1.0]], [[2 * zeta]], [[1.0]]),
        law,
        forcing,
        tk.frequency_parameter,
    )
    b = tk.FourierBasis(3, 64)
    branch = tk.continuation(problem, b, np.zeros((1, b.size)), 0.5, 0.52, 0.01)
    s = branch.solutions[0]
    expected = 0.1 / math.hypot(1 - s.omega**2, 2 * zeta * s.omega)
    assert math.hypot(s.y[0, 1], s.y[0, 2]) == pytest.approx(expected, rel=1e-9)
    out = tk.monodromy_stability(problem, b, s)
    assert out.method == "monodromy"
    assert out[0] is True


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'modal'"):
        _ = tk.modal


def test_the_package_is_typed():
    from importlib.resources import files

    assert files("torsionkit").joinpath("py.typed").is_file()


def test_units_is_the_toolkits_registry():
    assert isinstance(tk.units, pint.UnitRegistry)
    assert (1 * tk.units.rpm).to("rad/s").magnitude == pytest.approx(RPM, rel=1e-15)


# ---------------------------------------------------------------- units at the door


@pytest.mark.parametrize(
    ("value", "kind", "expected"),
    [
        (pint.UnitRegistry().Quantity(500, "N*m/deg"), "rotational stiffness", 500 * 180 / math.pi),
        (pint.UnitRegistry().Quantity(800, "rpm"), "angular speed", 800 * RPM),
        (pint.UnitRegistry().Quantity(0.25, "deg"), "angle", 0.25 * math.pi / 180),
        (pint.UnitRegistry().Quantity(88, "degC"), "temperature", 361.15),
    ],
    ids=["stiffness", "speed", "angle", "offset unit"],
)
def test_quantities_of_any_registry_convert_like_strings(value, kind, expected):
    # the same conversion as the model files' unit strings, whose factors test_units holds
    assert to_si(value, kind) == pytest.approx(expected, rel=1e-12)
    assert to_si(value, kind) == pytest.approx(to_si(f"{value.magnitude} {value.units}", kind))


@pytest.mark.parametrize(
    ("value", "kind", "fragment"),
    [
        (tk.units.Quantity(209.44, "N*m"), "rotational stiffness", "no angle in its denominator"),
        (tk.units.Quantity(50, "Hz"), "angular speed", "ambiguous"),
        (tk.units.Quantity(1, "kHz"), "angular speed", "ambiguous"),
        (tk.units.Quantity(3, "mHz"), "angular speed", "ambiguous"),
        (tk.units.Quantity(1, "rad/s"), "frequency", "not a frequency"),
        (tk.units.Quantity(5, "kg"), "rotational stiffness", "not a rotational stiffness"),
    ],
)
def test_quantities_of_the_wrong_dimension_or_angle_are_refused(value, kind, fragment):
    with pytest.raises(UnitError, match=fragment):
        to_si(value, kind)


def test_a_component_takes_a_quantity():
    shaft = Shaft(
        name="s", upstream="a", downstream="b", stiffness=tk.units.Quantity(500, "N*m/deg")
    )
    assert shaft.stiffness == pytest.approx(500 * 180 / math.pi, rel=1e-12)
    with pytest.raises(ValueError, match="no angle in its denominator"):
        Shaft(name="s", upstream="a", downstream="b", stiffness=tk.units.Quantity(500, "N*m"))


def test_arrays_convert_as_quantities_strings_or_si_numbers():
    rpm = np.linspace(100, 700, 7)
    expected = rpm * RPM
    np.testing.assert_allclose(si_values(rpm * tk.units.rpm, "angular speed", "s"), expected)
    np.testing.assert_allclose(
        si_values([f"{x} rpm" for x in rpm], "angular speed", "s"), expected, rtol=1e-15
    )
    np.testing.assert_array_equal(si_values(expected, "angular speed", "s"), expected)
    with pytest.raises(UnitError, match=r"speeds: .*ambiguous"):
        si_values(np.ones(3) * tk.units.Hz, "angular speed", "speeds")
    with pytest.raises(UnitError, match="speeds: not a finite number"):
        si_values([1.0, math.nan], "angular speed", "speeds")


@pytest.fixture(scope="module")
def model():
    return tk.read_model("compact-fwd")


def test_campbell_takes_speeds_in_rpm(model):
    rpm = np.linspace(1000, 3000, 5)
    with_units = tk.campbell(model, rpm * tk.units.rpm, gears=[3])
    in_si = tk.campbell(model, rpm * RPM, gears=[3])
    np.testing.assert_allclose(with_units.branches[0].speeds, rpm * RPM, rtol=1e-15)
    np.testing.assert_array_equal(with_units.branches[0].frequencies, in_si.branches[0].frequencies)
    with pytest.raises(UnitError, match="speeds"):
        tk.campbell(model, rpm * tk.units.Hz, gears=[3])


def test_frequency_response_takes_hertz_and_refuses_an_angular_speed(model):
    lin = tk.linearize(model, "drive-3")
    a = tk.frequency_response(lin, ["engine"], ["hub"], [10, 100] * tk.units.Hz)
    b = tk.frequency_response(lin, ["engine"], ["hub"], np.array([10.0, 100.0]))
    np.testing.assert_array_equal(a.response, b.response)
    with pytest.raises(UnitError, match="not a frequency"):
        tk.frequency_response(lin, ["engine"], ["hub"], [10, 100] * tk.units.rpm)


def test_harmonic_balance_is_the_sweep_of_the_command_line(model):
    # the one-call door gives the sweep DrivetrainHB gives with the same settings
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.toolkit.operating_points import operating_point

    result = tk.harmonic_balance(
        model, "drive-3", ("1500 rpm", "2000 rpm"), harmonics=8, points=10, stability=False
    )
    direct = DrivetrainHB(model, operating_point("drive-3"), harmonics=8).sweep(
        1500 * RPM, 2000 * RPM, points=10, stability=False
    )
    np.testing.assert_array_equal(result.speeds, direct.speeds)
    text = repr(result)
    assert "1500 … 2000 rpm" in text
    assert "drive-3" in text
    assert len(text.splitlines()) <= 14
    with pytest.raises(UnitError, match="ambiguous"):
        tk.harmonic_balance(model, "drive-3", [25, 30] * tk.units.Hz, harmonics=8)


# ---------------------------------------------------------------- results show themselves


def test_results_show_a_few_lines_and_a_table(model):
    lin = tk.linearize(model, "drive-3")
    results = {
        "linear model": lin,
        "modes": tk.modes(lin),
        "campbell": tk.campbell(model, [1000, 3000] * tk.units.rpm, gears=[3]),
        "frequency response": tk.frequency_response(lin, ["engine"], ["hub"], [10, 100]),
        "operating state": lin.state,
        "vehicle model": model,
    }
    for name, result in results.items():
        text = repr(result)
        assert 2 <= len(text.splitlines()) <= 14, name
        assert len(text) < 1500, name
        html = result._repr_html_()
        assert html.startswith("<div>"), name
        assert "<table>" in html, name
    modes = results["modes"]
    flexible = [m for m in modes.modes if not m.rigid_body]
    assert f"{flexible[0].frequency:.4g} Hz" in repr(modes)  # the key figures, not the arrays
    assert "drive-3" in repr(modes)


def test_the_html_view_escapes_names():
    from torsionkit.toolkit.display import Summary, to_html

    html = to_html(Summary("<script>alert(1)</script>", [("a<b", "<img src=x>")]))
    assert "<script>" not in html
    assert "<img" not in html
    assert "&lt;script&gt;" in html


def test_test_data_are_read_by_their_bundled_name_and_show_their_channels():
    from torsionkit.datasets.bundled_tests import resolve_test_data

    by_name = tk.read_test_data("compact-fwd-runup-3")
    by_path = tk.read_test_data(resolve_test_data("compact-fwd-runup-3"))
    assert by_name.table.equals(by_path.table)
    text = repr(by_name)
    assert "engine_encoder [V]" in text
    assert f"{len(by_name.table)}" in text
    assert len(text.splitlines()) <= 14


DOCS = Path(__file__).resolve().parents[1]


def _blocks(path: Path, language: str) -> list[str]:
    """Return the fenced code blocks of a Markdown file whose info string is ``language``."""
    blocks, current, info = [], None, None
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            if current is None:
                current, info = [], line[3:].strip()
            else:
                if info == language:
                    blocks.append("\n".join(current))
                current = None
        elif current is not None:
            current.append(line)
    return blocks


def test_the_readme_python_block_runs():
    (block,) = [b for b in _blocks(DOCS / "README.md", "python") if "import torsionkit as tk" in b]
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)
    assert namespace["hb"].speeds[0] == pytest.approx(1500 * RPM, rel=1e-12)
    assert len(namespace["cb"].crossings) > 0


def test_the_docs_show_the_repr_of_the_modes_as_it_is(model):
    (shown,) = [b for b in _blocks(DOCS / "docs" / "python-api.md", "") if "Modes of" in b]
    lines = [line for line in shown.splitlines() if line.strip() != "…"]
    actual = repr(tk.modes(tk.linearize(model, "drive-3"))).splitlines()
    assert actual[: len(lines)] == lines


REGISTRY = (
    "from torsionkit.toolkit.units import registry, to_si; registry(); "
    "print(to_si('800 rpm', 'angular speed'))"
)


def test_the_unit_registry_cache_is_built_once_and_survives_damage(tmp_path):
    env = {**os.environ, "TORSIONKIT_CACHE": str(tmp_path)}

    def convert():
        run = subprocess.run(
            [sys.executable, "-c", REGISTRY], capture_output=True, text=True, check=True, env=env
        )
        return float(run.stdout)

    assert convert() == pytest.approx(800 * RPM, rel=1e-15)
    (folder,) = tmp_path.glob("pint-*")
    files = sorted(folder.iterdir())
    assert any(f.suffix == ".pickle" for f in files)
    assert not list(tmp_path.glob(".pint-*"))  # no scratch left
    for f in files:  # truncate every cached file: the next process rebuilds the cache
        f.write_bytes(f.read_bytes()[:10])
    assert convert() == pytest.approx(800 * RPM, rel=1e-15)
    assert convert() == pytest.approx(800 * RPM, rel=1e-15)
    assert all(f.stat().st_size > 10 for f in folder.iterdir() if f.suffix == ".pickle")


def test_linear_results_plot_their_data(model, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    lin = tk.linearize(model, "drive-3")
    fr = tk.frequency_response(lin, ["engine"], ["hub", "input_shaft"], np.geomspace(1, 500, 50))
    mag, ph = fr.plot()
    lines = mag.get_lines()
    assert len(lines) == 2
    np.testing.assert_array_equal(lines[1].get_ydata(), np.abs(fr.response[1, 0]))
    np.testing.assert_allclose(
        ph.get_lines()[0].get_ydata(), np.degrees(np.angle(fr.response[0, 0]))
    )
    # one output of several, named and coloured as one variant among others (the report's use)
    (one, _) = fr.plot(phase=False, outputs=["input_shaft"], label="modified", color="C3")
    (line,) = one.get_lines()
    np.testing.assert_array_equal(line.get_ydata(), np.abs(fr.response[1, 0]))
    assert (line.get_label(), line.get_color()) == ("modified", "C3")
    modes = tk.modes(lin)
    ax = modes.plot("shapes")
    flexible = [m for m in modes.modes if not m.rigid_body and m.frequency < 300]
    assert len(ax.get_lines()) == len(flexible) + 1  # and the zero line
    bars = modes.plot("energy")
    assert bars.patches  # the energy shares
    path = tmp_path / "modes.png"
    ax.figure.savefig(path)
    assert path.stat().st_size > 10_000
    with pytest.raises(ConfigurationError, match="unknown plot"):
        modes.plot("waterfall")


def test_multi_dimensional_results_export_to_xarray(model):
    cb = tk.campbell(model, np.linspace(1000, 3000, 5) * tk.units.rpm, gears=[3])
    ds = cb.to_xarray()
    assert ds["frequency"].dims == ("branch", "speed", "mode")
    branch = cb.branches[1]
    modes = branch.frequencies.shape[1]
    selected = ds["frequency"].sel(branch=f"gear 3 {branch.condition}").values[:, :modes]
    np.testing.assert_array_equal(selected, branch.frequencies)
    np.testing.assert_allclose(ds["rpm"], [1000, 1500, 2000, 2500, 3000])
    hb = tk.harmonic_balance(model, "drive-3", ("1500 rpm", "1700 rpm"), harmonics=8, points=5)
    hx = hb.to_xarray(dofs=["engine", "input_shaft"])
    np.testing.assert_array_equal(
        hx["speed_amplitude"].sel(order=2.0, dof="input_shaft"), hb.dof_speed("input_shaft", 2.0)
    )
    assert hx["speed_amplitude"].attrs["units"] == "rad/s"


def test_order_cuts_and_maps_of_a_measurement_plot_and_export():
    import matplotlib

    matplotlib.use("Agg")
    from torsionkit.datasets.analysis import measured_orders
    from torsionkit.nonlinear.signals.order_tracking import order_map, resample_to_angle

    t = np.arange(0.0, 2.0, 1 / 2000)
    theta = 1500 * RPM * t + 0.5 * 200 * RPM * t**2  # a run-up at 200 rpm/s
    x = (1500 + 200 * t) * RPM + 20 * RPM * np.cos(2 * theta)

    def theta_of(tt):
        return np.interp(tt, t, theta, left=np.nan, right=np.nan)

    def time_of(aa):
        return np.interp(aa, theta, t, left=np.nan, right=np.nan)

    signal = resample_to_angle("n", t, x, theta_of, time_of, samples_per_rev=64)
    waterfall = order_map(signal, revolutions=8)
    da = waterfall.to_xarray()
    assert da.dims == ("block", "order")
    np.testing.assert_array_equal(da.values, waterfall.amplitude)
    peak = float(da.sel(order=2.0).mean())
    assert peak == pytest.approx(20 * RPM, rel=1e-3)  # order_map's documented 0.1 %
    ax = waterfall.plot(unit="rpm", scale=30 / np.pi)
    assert ax.collections  # the colour mesh
    data = tk.read_test_data("compact-fwd-runup-3")
    cut = measured_orders(data, (2.0,)).cuts()[0]
    line = cut.plot().get_lines()[0]
    np.testing.assert_array_equal(line.get_ydata(), cut.amplitude)
