"""The three-stage design procedure: the requirements, rapid design (section 4, simplified model),
detailed design and the check of a design (section 5, ideal model), and a design's summary."""
