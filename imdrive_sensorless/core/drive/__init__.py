"""The simulated drive: motor, inverter, sensors, encoder, load, the plant."""
