"""FastAPI application and command line of the BiFAC3 design explorer (thin over bifac3_model)."""
