"""The supply loop: the supply side fitted to recorded transients (:mod:`.fit`), then the named supply
effect the residual needs found, judged on held-out runs (:mod:`.run`, on the loop skeleton
:mod:`bifac3_model.identification.skeleton`) and reported (:mod:`.report`)."""
