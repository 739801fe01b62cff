"""A live view of a running bench: the stream its nodes publish (:mod:`~hydrahil.monitor.publisher`)
and the terminal dashboard that reads it (:mod:`~hydrahil.monitor.dashboard`)."""
