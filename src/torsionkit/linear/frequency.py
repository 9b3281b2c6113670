"""Frequency response by one batched solve of the dynamic stiffness over all frequencies."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from torsionkit.linear.linearization import LinearModel
from torsionkit.toolkit.display import Summary, listing, shows_summary, span
from torsionkit.toolkit.units import si_values

_UNITS = {
    "angle": "rad/(N·m)",
    "speed": "rad/s/(N·m)",
    "acceleration": "rad/s²/(N·m)",
    "torque": "N·m/(N·m)",
}


@shows_summary
@dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """Complex frequency response H[output, input, frequency].

    Parameters
    ----------
    frequencies : ndarray
        Frequencies. [Hz]
    response : ndarray
        Complex response, shape (outputs, inputs, frequencies); units per output in ``units``.
    inputs, outputs : tuple of str
        Input and output names.
    units : tuple of str
        Unit of each output's response per unit input torque.
    """

    frequencies: NDArray
    response: NDArray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    units: tuple[str, ...]

    def overview(self) -> Summary:
        """Return the inputs, outputs and the frequency range."""
        f = self.frequencies
        rows = [
            ("inputs", listing(self.inputs)),
            ("outputs", listing(self.outputs)),
            ("frequencies", span(f, "Hz")),
        ]
        return Summary("Frequency response", rows)

    def magnitude(self, output: str, input: str) -> NDArray:
        """|H| of one pair (units in ``units``)."""
        return np.abs(self.response[self.outputs.index(output), self.inputs.index(input)])

    def phase(self, output: str, input: str) -> NDArray:
        """Phase of one pair. [rad]"""
        return np.angle(self.response[self.outputs.index(output), self.inputs.index(input)])

    def plot(self, ax=None, *, phase: bool = True, outputs=None, label=None, color=None):
        """Draw the Bode diagram (:func:`torsionkit.reports.linear_plots.bode`); return its axes.

        ``outputs`` picks outputs (default all), ``label`` and ``color`` name and colour the
        curves (e.g. one variant among several on the same axes).
        """
        # deferred: the figures load matplotlib; the analysis needs none of it
        from torsionkit.reports import linear_plots

        return linear_plots.bode(
            self, ax=ax, phase=phase, outputs=outputs, label=label, color=color
        )

    def to_dataframe(self) -> pd.DataFrame:
        """Long table: frequency_hz, input, output, magnitude, phase_deg, unit."""
        rows = []
        for o, out in enumerate(self.outputs):
            for i, inp in enumerate(self.inputs):
                h = self.response[o, i]
                rows.append(
                    pd.DataFrame(
                        {
                            "frequency_hz": self.frequencies,
                            "input": inp,
                            "output": out,
                            "magnitude": np.abs(h),
                            "phase_deg": np.degrees(np.angle(h)),
                            "unit": self.units[o],
                        }
                    )
                )
        return pd.concat(rows, ignore_index=True)


def frequency_response(
    lin: LinearModel, inputs: list[str], outputs: list[str], frequencies: NDArray
) -> FrequencyResponse:
    """Steady-state response of ``outputs`` to unit harmonic ``inputs`` at ``frequencies`` [Hz].

    Z(ω) = K + i·H − ω²M + iωC is assembled once per frequency as one stacked array and solved
    in one batched call; structural damping H enters exactly.
    """
    f = si_values(frequencies, "frequency", "frequencies")
    w = 2 * np.pi * f
    z = (
        lin.stiffness[None]
        + 1j * lin.structural[None]
        - (w**2)[:, None, None] * lin.mass[None]
        + (1j * w)[:, None, None] * lin.damping[None]
    )
    b = np.column_stack([lin.input_vector(u) for u in inputs])
    q = np.linalg.solve(z, np.broadcast_to(b, (len(f), *b.shape)))  # (freq, n, inputs)
    response = np.empty((len(outputs), len(inputs), len(f)), complex)
    units = []
    for o, name in enumerate(outputs):
        row, quantity, element = lin.output_row(name)
        angle = np.einsum("n,fni->if", row, q)
        if quantity == "speed":
            angle = angle * (1j * w)
        elif quantity == "acceleration":
            angle = angle * (-(w**2))
        elif quantity == "torque":
            k_e, c_e, eta = lin.element_tangent(element)
            angle = angle * (k_e * (1 + 1j * eta) + 1j * w * c_e)
        response[o] = angle
        units.append(_UNITS.get(quantity, "rad/(N·m)"))
    return FrequencyResponse(f, response, tuple(inputs), tuple(outputs), tuple(units))


def frequency_response_loop(
    lin: LinearModel, inputs: list[str], outputs: list[str], frequencies: NDArray
) -> FrequencyResponse:
    """Compute :func:`frequency_response` with one solve per frequency (benchmark baseline)."""
    frequencies = si_values(frequencies, "frequency", "frequencies")
    responses = [
        frequency_response(lin, inputs, outputs, np.array([fk])).response[..., 0]
        for fk in frequencies
    ]
    return FrequencyResponse(
        frequencies,
        np.stack(responses, axis=-1),
        tuple(inputs),
        tuple(outputs),
        tuple(_UNITS["angle"] for _ in outputs),
    )


def transmissibility(
    lin: LinearModel, source: str, target: str, frequencies: NDArray, excitation: str = "engine"
) -> NDArray:
    """Speed transmissibility H_target/H_source under ``excitation`` (default the engine). [-]

    E.g. ``transmissibility(lin, "engine", "input_shaft", f)``: how much of the engine's speed
    fluctuation reaches the transmission input at each frequency [Hz] (complex).
    """
    fr = frequency_response(lin, [excitation], [f"{source}.speed", f"{target}.speed"], frequencies)
    return fr.response[1, 0] / fr.response[0, 0]
