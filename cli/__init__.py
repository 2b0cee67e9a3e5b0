"""The `dlo` command: parses paths and options, loads artifacts, calls a stage, saves."""
