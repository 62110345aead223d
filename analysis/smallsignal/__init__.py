"""Small-signal analysis: linearization, modes, residues and signal ranking, ringdown identification."""
