"""zennet application layer: scenario files, the ``zennet`` command line, benchmarks."""
