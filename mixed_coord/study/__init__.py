"""Studies: sweeps over scenario fields, the paper study, claim checks, figures."""
