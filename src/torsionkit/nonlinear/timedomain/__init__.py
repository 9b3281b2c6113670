"""The compiled time-domain simulator of engine and drivetrain, maneuvers, rattle metrics."""
