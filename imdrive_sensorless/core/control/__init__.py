"""The PI cascade (current, flux and speed loops, anti-windup) and the speed reference."""
