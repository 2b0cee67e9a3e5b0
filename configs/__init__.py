"""Named presets: one folder of stage configs (one TOML per stage) per way of running the cell.
``fullrun``: the paper's complete assembly run (Fig. 5, Sec. IV-C), which `make run` and `dlo
experiment assembly` use. The stages' own defaults are the bin-picking experiment's (Sec. IV-A).
Installed as the data package dlo.configs (pyproject's package-dir)."""
