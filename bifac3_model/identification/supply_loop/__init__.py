"""The supply loop: the supply side fitted to recorded transients (:mod:`.fit`), then the named supply
effect the residual needs found, judged on held-out runs and reported (:mod:`.run`)."""
