"""The reference car in other layouts, as model dictionaries, for the tests.

``rear_wheel_drive``: a propshaft from the gearbox output to a hypoid final drive in an axle
carrier on its own mounts, the half shafts to the rear wheels. ``layshaft``: the five-speed
two-shaft box replaced by a layshaft box with a direct fourth gear (overall ratios close to the
original ones). Values are the reference car's where it has them, typical of the class otherwise.
"""

from __future__ import annotations

import copy
import tomllib

from torsionkit.toolkit.registry import registered_model_path


def reference() -> dict:
    """Return the bundled reference car ``compact-fwd`` as its model dictionary."""
    with registered_model_path("compact-fwd").open("rb") as f:
        return tomllib.load(f)


def component(data: dict, name: str) -> dict:
    """Return the component table called ``name``."""
    return next(c for c in data["component"] if c.get("name") == name)


def rear_wheel_drive(data: dict | None = None) -> dict:
    """Return ``data`` (default: the reference car) turned rear-wheel drive."""
    data = copy.deepcopy(reference() if data is None else data)
    data["name"] = "rwd-test"
    final = component(data, "final_drive")
    final.update(drive="pinion", axes="crossed", housing="axle_carrier")
    component(data, "halfshaft_left")["downstream"] = "wheel_rear_left"
    component(data, "halfshaft_right")["downstream"] = "wheel_rear_right"
    data["component"] += [
        {"type": "inertia", "name": "pinion", "inertia": "2.0e-3 kg*m^2"},
        {
            "type": "shaft",
            "name": "propshaft",
            "upstream": "output_shaft",
            "downstream": "pinion",
            "stiffness": "15000 N*m/rad",
        },
        {
            "type": "housing",
            "name": "axle_carrier",
            "inertia": "2.5 kg*m^2",
            "mount_stiffness": "120 kN*m/rad",
            "mount_damping_ratio": 0.1,
        },
    ]
    return data


LAYSHAFT_GEARS = (
    {"number": 1, "teeth_drive": 14, "teeth_driven": 28, "free": "driven"},
    {"number": 2, "teeth_drive": 22, "teeth_driven": 25, "free": "driven"},
    {"number": 3, "teeth_drive": 29, "teeth_driven": 22, "free": "driven"},
    {"number": 4, "direct": True},
    {"number": 5, "teeth_drive": 34, "teeth_driven": 16, "free": "drive"},
)
"""Gears of the layshaft box: pairs from the layshaft to the output shaft, a direct 4th."""


def layshaft(data: dict | None = None) -> dict:
    """Return ``data`` (default: the reference car) with a layshaft gearbox."""
    data = copy.deepcopy(reference() if data is None else data)
    data["name"] = "layshaft-test"
    box = component(data, "gearbox")
    box.update(
        layout="layshaft",
        layshaft="layshaft",
        constant_mesh={"teeth_drive": 17, "teeth_driven": 29},
        gear=[
            {**g, "free_inertia": "0.30e-3 kg*m^2"} if not g.get("direct") else dict(g)
            for g in LAYSHAFT_GEARS
        ],
    )
    data["component"].append({"type": "inertia", "name": "layshaft", "inertia": "2.5e-3 kg*m^2"})
    return data


def all_wheel_drive(data: dict | None = None) -> dict:
    """Return ``data`` (default: the reference car) turned all-wheel drive.

    The rear-wheel-drive layout with a transfer case on the gearbox output: an open centre
    differential splits the torque between the rear propshaft and a transfer chain to the front
    propshaft; a hypoid front final drive in a front axle carrier, its differential and half
    shafts to the front wheels. The transfer case and the front carrier are housings of their own.
    """
    data = rear_wheel_drive(data)
    data["name"] = "awd-test"
    component(data, "propshaft")["upstream"] = "rear_output"

    def inertia(name: str, value: str) -> dict:
        return {"type": "inertia", "name": name, "inertia": value}

    def shaft(name: str, upstream: str, downstream: str, stiffness: str) -> dict:
        return {
            "type": "shaft",
            "name": name,
            "upstream": upstream,
            "downstream": downstream,
            "stiffness": stiffness,
        }

    data["component"] += [
        inertia("centre_case", "8e-3 kg*m^2"),
        inertia("front_output", "1.5e-3 kg*m^2"),
        inertia("rear_output", "1.5e-3 kg*m^2"),
        inertia("front_shaft", "1.5e-3 kg*m^2"),
        inertia("front_pinion", "1.5e-3 kg*m^2"),
        inertia("front_differential", "0.025 kg*m^2"),
        inertia("front_side_left", "1.5e-3 kg*m^2"),
        inertia("front_side_right", "1.5e-3 kg*m^2"),
        shaft("transfer_input", "output_shaft", "centre_case", "60000 N*m/rad"),
        {
            "type": "differential",
            "name": "centre_differential",
            "case": "centre_case",
            "left": "front_output",
            "right": "rear_output",
        },
        {
            "type": "gear_pair",
            "name": "transfer_gear",
            "drive": "front_output",
            "driven": "front_shaft",
            "teeth_drive": 31,
            "teeth_driven": 29,
            "external": False,  # a chain: both sprockets turn one way
            "housing": "transfer_case",
        },
        shaft("front_propshaft", "front_shaft", "front_pinion", "12000 N*m/rad"),
        {
            "type": "gear_pair",
            "name": "front_final_drive",
            "drive": "front_pinion",
            "driven": "front_differential",
            "ratio": 65 / 16 * 31 / 29,  # with the chain 29/31, the rear axle's overall 65/16
            "axes": "crossed",
            "housing": "front_carrier",
        },
        {
            "type": "differential",
            "name": "front_open_differential",
            "case": "front_differential",
            "left": "front_side_left",
            "right": "front_side_right",
        },
        shaft("front_halfshaft_left", "front_side_left", "wheel_front_left", "9000 N*m/rad"),
        shaft("front_halfshaft_right", "front_side_right", "wheel_front_right", "9000 N*m/rad"),
        {
            "type": "housing",
            "name": "transfer_case",
            "inertia": "0.8 kg*m^2",
            "mount_stiffness": "80 kN*m/rad",
            "mounted_on": "housing",
        },
        {
            "type": "housing",
            "name": "front_carrier",
            "inertia": "1.5 kg*m^2",
            "mount_stiffness": "100 kN*m/rad",
        },
    ]
    return data
