"""Sub-commands of `micad`; each module here is discovered by `runtime.cli`."""
