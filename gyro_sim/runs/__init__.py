"""Rate profiles and headless runs: what drives the emulator and writes a run to MCAP."""
