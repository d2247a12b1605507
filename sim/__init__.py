"""What MuJoCo *does*: headless runs, wrenches, drift verdicts, MCAP writing, the CLI."""
