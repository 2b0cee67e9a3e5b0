"""The paper's experiments and the benchmarks: short drivers over the stage functions, above the
stages and below the commands (dlo.cli -> dlo.experiments -> dlo.stages -> dlo). Each module is
one experiment; its command in dlo.cli only parses options and prints the lines it yields."""
