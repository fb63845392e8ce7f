"""The paper's simulation figures and their claims (``cellwet reproduce``), the simulator's
validation study (``cellwet validate``) and the 2D check of the rectangle theory."""
