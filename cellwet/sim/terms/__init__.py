"""One module per physical term of the Stokes equation (S2) and the phase-field equation (S1)."""
