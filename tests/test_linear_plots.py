"""The linear results draw themselves: Campbell diagrams and order responses fit the engine."""

import math

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

RPM = math.pi / 30


def _order_lines(ax) -> list[float]:
    """Orders of the drawn order lines, from their slopes [Hz per rev/s]."""
    orders = []
    for line in ax.get_lines():
        if str(line.get_gid() or "").startswith("order-"):
            (x0, x1), (y0, y1) = line.get_xdata(), line.get_ydata()
            orders.append(round(60.0 * (y1 - y0) / (x1 - x0), 9))
    return sorted(orders)


@pytest.fixture(scope="module")
def mwm_campbell():
    from torsionkit.linear.campbell_diagram import campbell
    from torsionkit.toolkit.modelfile import read_model

    return campbell(read_model("mwm-6cyl"), np.linspace(1000, 2600, 9) * RPM)


def test_six_cylinder_campbell_draws_orders_3_6_9_up_to_its_crank_mode(mwm_campbell):
    import matplotlib.pyplot as plt

    ax = mwm_campbell.plot()
    assert _order_lines(ax) == [3.0, 6.0, 9.0]
    # The first crank mode, about 217 Hz (the case's README), is met by order 6 and 9 in
    # 1000-2600 rpm: it is on the chart, below the top of order 9 (9 × 2600/60 = 390 Hz).
    lo, top = ax.get_ylim()
    assert lo == 0.0
    assert 217.0 < top <= 9 * 2600 / 60 + 1e-9
    drawn = [ln for ln in ax.get_lines() if not str(ln.get_gid() or "").startswith("order-")]
    assert any(np.all(np.abs(ln.get_ydata() - 217.0) < 5.0) for ln in drawn)
    assert ax.get_xlim() == pytest.approx((1000.0, 2600.0))
    plt.close(ax.figure)


def test_four_cylinder_campbell_draws_orders_2_4_6():
    import matplotlib.pyplot as plt

    from torsionkit.linear.campbell_diagram import campbell
    from torsionkit.toolkit.modelfile import read_model

    result = campbell(read_model("compact-fwd"), np.linspace(1500, 2600, 5) * RPM, gears=[3])
    ax = result.plot(speed_range=(1500 * RPM, 2600 * RPM))
    assert _order_lines(ax) == [2.0, 4.0, 6.0]
    plt.close(ax.figure)


def test_order_response_plot_draws_each_order_in_rpm():
    import matplotlib.pyplot as plt

    from torsionkit.datasets import BUNDLED
    from torsionkit.linear import linearize
    from torsionkit.linear.orders import engine_harmonics, order_response
    from torsionkit.toolkit.modelfile import read_model

    model = read_model("mwm-6cyl")
    harmonics = engine_harmonics(model, BUNDLED["mwm-6cyl"].file.parent)
    speeds = np.linspace(1000, 2600, 41) * RPM
    result = order_response(linearize(model, None), harmonics, speeds, ["pulley"], [3.0, 6.0])
    ax = result.plot("pulley", label="mwm")
    lines = ax.get_lines()
    assert [ln.get_label() for ln in lines] == ["mwm order 3", "mwm order 6"]
    for line, order in zip(lines, (3.0, 6.0), strict=True):
        np.testing.assert_allclose(line.get_xdata(), speeds / RPM)
        np.testing.assert_allclose(line.get_ydata(), result.amplitude("pulley", order) / RPM)
    assert ax.get_ylabel() == "pulley [rpm, 0-peak]"
    plt.close(ax.figure)
