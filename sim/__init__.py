"""What MuJoCo *does*: the headless check, wrenches, drift verdicts, MCAP writing."""
