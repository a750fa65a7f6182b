"""Identification from measured data: the datasets (static campaigns and transient runs), synthetic
test benches, the supply parameters from response times, and the two measured-data loops (the static
force loop and the supply loop) with their fits, effects and reports, both run by one loop skeleton
(:mod:`.skeleton`)."""
