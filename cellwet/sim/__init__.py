"""Phase-field model of a 2D vertical cross-section of a crawling cell (paper Eqs. S1-S2)."""
