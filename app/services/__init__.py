"""The application's use cases, one function each: what a router, the command line, the report page
and the job runner call.

A service takes the validated request models of :mod:`app.schemas` (the input as data, already
checked at the edge), library objects or plain values, and the store or settings it needs as
arguments; it returns library results or plain data (a job's work returns the dict it stores). It
never sees a ``Request``, a dependency or an HTTP status: the library's errors (and the store's
NotFound) propagate, and :mod:`app.failures` says what each one answers. The answers' JSON forms
are :mod:`app.answers`' and :mod:`app.report`'s.

* :mod:`.design` - rapid design (size, evaluate), detailed characteristics and check, identified
  characteristics.
* :mod:`.forces` - the force models on arrays of operating points.
* :mod:`.dynamics` - isometric step responses, the actuator driving a load, the replay of a record.
* :mod:`.datasets` - stored campaigns: what is kept of an upload, the campaigns a fit or a loop uses.
* :mod:`.measured` - the fit, the measured-data loop (at once or as a job's work), the supply fit.
* :mod:`.supply` - the supply loop's work.
* :mod:`.studies` - a study's plan and work, its engine, its result stored with a design.
* :mod:`.designs` - a stored design read again and summarised.
* :mod:`.jobs` - submitting work as a job, finding and stopping one.
"""
