"""One module per stage; each exposes one function from typed inputs + config to typed outputs."""
