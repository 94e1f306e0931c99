"""Independent references for the physics checks (written from the model, never from maglev_env)."""
