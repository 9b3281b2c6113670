"""Linear analysis of operating-point linearizations (modes, frequency response, Campbell)."""
