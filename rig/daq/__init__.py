"""DAQ: the MCAP session format and the logger process that writes it."""
