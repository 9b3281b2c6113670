"""The model description: components, assembly, model files and the command line."""

from torsionkit.toolkit.assembly import Constraint, Drivetrain, Element, assemble
from torsionkit.toolkit.components import (
    GROUND,
    ArcSpringStage,
    Backlash,
    Clutch,
    ConstantMesh,
    Differential,
    Drag,
    DualMassFlywheel,
    Gearbox,
    GearboxGear,
    GearPair,
    Housing,
    Inertia,
    Isolator,
    IsolatorStage,
    Shaft,
    Vehicle,
)
from torsionkit.toolkit.engine_spec import Engine
from torsionkit.toolkit.model import VehicleModel
from torsionkit.toolkit.modelfile import model_from_dict, model_to_dict, read_model, write_model
from torsionkit.toolkit.sources import SourceOrder, TorqueSource

__all__ = [
    "GROUND",
    "ArcSpringStage",
    "Backlash",
    "Clutch",
    "ConstantMesh",
    "Constraint",
    "Differential",
    "Drag",
    "Drivetrain",
    "DualMassFlywheel",
    "Element",
    "Engine",
    "GearPair",
    "Gearbox",
    "GearboxGear",
    "Housing",
    "Inertia",
    "Isolator",
    "IsolatorStage",
    "Shaft",
    "SourceOrder",
    "TorqueSource",
    "Vehicle",
    "VehicleModel",
    "assemble",
    "model_from_dict",
    "model_to_dict",
    "read_model",
    "write_model",
]
